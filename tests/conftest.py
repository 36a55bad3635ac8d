"""Shared test helpers."""

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

# Default run logs (runs/<stamp>-<controller>.mcap) go to a temp dir, not the checkout. Set
# before anything imports rigd: Config's default LogConfig() reads $RIGD_LOG_DIR once, when
# rigd.config is imported (set after it, every in-process run without --log wrote to runs/),
# and before test modules copy os.environ for their subprocesses.
_RUNS = tempfile.mkdtemp(prefix="rigd-test-runs-")
os.environ["RIGD_LOG_DIR"] = _RUNS

import pytest  # noqa: E402

from rigd import build  # noqa: E402
from rigd.runtime.loop import Loop  # noqa: E402
from rigd.runtime.parts import LoopParts  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# what set-up and Python itself leave in a checkout; anything else a test run adds is a leak
_OWN = {".git", ".venv", "__pycache__", ".pytest_cache", ".hypothesis", "build"}


def _checkout_files() -> set[str]:
    out = set()
    for d, dirs, files in os.walk(ROOT):
        dirs[:] = [x for x in dirs if x not in _OWN and not x.endswith(".egg-info")]
        out.update(os.path.relpath(os.path.join(d, f), ROOT) for f in files
                   if not f.endswith(".so"))  # compiled tick modules (tools/compile.py)
    return out


_BEFORE = _checkout_files()


# the modules that take longest (a minute or more of a worker: --durations=0), handed out
# first: loadscope gives whole modules to workers in this order (tools/test.sh turns off
# xdist's own reordering, by number of tests, which put the long modules of few tests last),
# so the long ones start on every core at once and the short ones fill the end. The wall-clock
# soak comes first: it waits more than it computes, beside the modules that compute.
LONG_FIRST = ("test_service_unattended", "test_config_fuzz", "test_chaos_files", "test_install",
              "test_log_corrupt", "test_study", "test_readme", "test_summaries",
              "test_offline_isolation", "test_hil_drivers", "test_chaos_resources", "test_cli",
              "test_hil_chaos", "test_chaos", "test_safety_matrix", "test_ctl_replies",
              "test_calibrate", "test_hil_faults", "test_accel", "test_chaos_numbers",
              "test_firmware", "test_chaos_log", "test_logs_export", "test_log_names")


def pytest_configure(config):
    from support import cpu_profile

    cpu_profile.register(config)  # RIGD_TEST_CPU=DIR: where the CPU goes (tools/test_cpu.py)
    if not _worker(config) and config.getoption("numprocesses", None):
        _warm_hypothesis()
    config.addinivalue_line("markers", "quiet: needs the machine to itself (an emulator that "
                            "keeps real time); tools/test.sh runs these alone, before the rest")


def _warm_hypothesis() -> None:
    """Hypothesis' Unicode tables (its character categories and the UTF-8 codec's characters,
    ~4.5 CPU s), built once in .hypothesis/ by the xdist controller before its workers start:
    on a fresh clone each worker drawing text built them again."""
    import warnings

    from hypothesis import strategies as st

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # .example() outside a test warns that it is for the REPL
        st.text().example()


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONG_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.stem, len(rank)))  # stable: else as found


def _worker(config) -> bool:
    """This process is a pytest-xdist worker (the suite runs on every core: tools/test.sh)."""
    return hasattr(config, "workerinput")


def pytest_sessionfinish(session, exitstatus):
    """Fail the run if the tests left files in the checkout (a log in runs/, a stray output).
    Checked once, by the controller after every worker is done (a worker would see another's
    test mid-run); a worker hands the config fuzz's tally to it."""
    shutil.rmtree(_RUNS, ignore_errors=True)
    if _worker(session.config):
        from support.fuzz_tally import TALLY

        if TALLY["cases"]:
            session.config.workeroutput["config_fuzz"] = dict(TALLY)
        from support.log_chaos import TOTAL

        if TOTAL.cases:
            session.config.workeroutput["log_fuzz"] = TOTAL.to_dict()
        return
    left = sorted(_checkout_files() - _BEFORE)
    if left:
        shown = ", ".join(left[:10]) + (f" and {len(left) - 10} more" if len(left) > 10 else "")
        tr = session.config.pluginmanager.get_plugin("terminalreporter")
        tr.write("\n")
        tr.write_line(f"FAILED: the test run left {len(left)} file(s) in the checkout: {shown}",
                      red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


_FUZZ_TALLIES: list[dict] = []  # the workers' config fuzz tallies (pytest_testnodedown)
_LOG_FUZZ: list[dict] = []  # and their log corruption fuzz tallies


def pytest_testnodedown(node, error):
    """xdist, in the controller: a worker is done; keep its fuzz tallies."""
    out = getattr(node, "workeroutput", {})
    if out.get("config_fuzz"):
        _FUZZ_TALLIES.append(out["config_fuzz"])
    if out.get("log_fuzz"):
        _LOG_FUZZ.append(out["log_fuzz"])


def pytest_terminal_summary(terminalreporter):
    """The config fuzz's figure (tests/config/test_config_fuzz.py) and the log corruption
    fuzz's (tests/logs/test_log_corrupt.py's blocks), when they ran, summed over the workers."""
    from support import log_chaos
    from support.fuzz_tally import TALLY, report

    for tally in _FUZZ_TALLIES:
        TALLY.update(tally)
    if TALLY["cases"]:
        terminalreporter.write_line(report())
    for tally in _LOG_FUZZ:
        log_chaos.TOTAL.add(tally)
    if log_chaos.TOTAL.cases:
        terminalreporter.write_line("log corruption fuzz, its blocks summed (wall time: theirs, "
                                    "added):\n" + log_chaos.report(log_chaos.TOTAL,
                                                                   log_chaos.TOTAL.wall_s))


@pytest.fixture
def make_loop():
    """Build the daemon's Loop for a config, on the config's own driver (opened) unless given,
    on the config's clock unless given; `parts`: LoopParts' keywords (watchdog_s=...)."""

    def make(cfg, driver=None, sinks=(), clock=None, **parts):
        if driver is None:
            driver = build.driver(cfg)
            driver.open()
        return Loop(LoopParts(driver, build.law(cfg), build.references(cfg),
                              clock if clock is not None else build.clock(cfg),
                              cfg.rig.duration_s, 1.0 / cfg.loop.rate_hz, build.tank_stats(cfg),
                              list(sinks), **parts))

    return make


@pytest.fixture
def no_driver(monkeypatch):
    """Fail the test if anything builds a driver (bad input must touch no hardware)."""
    def refuse(cfg):
        raise AssertionError("a driver was built for input that should have been refused")
    monkeypatch.setattr(build, "driver", refuse)


@pytest.fixture
def small_fs(tmp_path):
    """small_fs("3m"): a real tmpfs of that size, mounted for the test, so a writer meets
    ENOSPC (or the free-space guard) for real; skips where nothing can be mounted."""
    mounted: list[Path] = []

    def mount(size: str) -> Path:
        d = tmp_path / f"fs{len(mounted)}-{size}"
        d.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
        mounted.append(d)
        return d

    yield mount
    for d in mounted:
        subprocess.run(["umount", "-l", str(d)], check=False)


@pytest.fixture(scope="session")
def firmware_build():
    """The compiled firmware and its simavr harness (tools/build_firmware.sh, run by set-up).
    Without them the test skips and says why, unless RIGD_REQUIRE_FIRMWARE=1 (CI sets it):
    then it fails, so a missing toolchain cannot pass as a skip."""
    from rigd.drivers.emulators.avr import missing

    why = missing()
    if why is not None:
        if os.environ.get("RIGD_REQUIRE_FIRMWARE") == "1":
            pytest.fail(f"RIGD_REQUIRE_FIRMWARE=1 but {why}")
        pytest.skip(why)


@pytest.fixture(scope="session")
def compiled_tick():
    """The tick's modules compiled (tools/compile.py, run by set-up), every one of them. Skips
    only where set-up could not compile them (no C compiler) and RIGD_REQUIRE_COMPILED is not 1
    (CI sets it): then compiled and pure cannot be compared here."""
    import sysconfig

    from rigd import accel

    cc = (sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(cc) is None:  # set-up could not compile: rigd runs as plain Python
        why = f"no C compiler ({cc}): the tick's modules cannot be compiled here"
        if os.environ.get("RIGD_REQUIRE_COMPILED") == "1":
            pytest.fail(f"RIGD_REQUIRE_COMPILED=1 but {why}")
        pytest.skip(why)
    built = [n for n in accel.MODULES if accel.up_to_date(n)]
    assert built == list(accel.MODULES), (
        f"compiled and up to date: {len(built)} of {len(accel.MODULES)} tick modules; "
        f"tools/setup.sh builds them (tools/compile.py)")


def run_both_ways(script: str, pure: bool, timeout: float = 300) -> dict:
    """`script`'s JSON output, run in a fresh interpreter with the tick compiled or as its
    source (RIGD_PURE=1); a stale build (which would run the source) fails."""
    import json
    import subprocess

    env = {**os.environ, "RIGD_PURE": "1" if pure else "0"}
    p = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=timeout)
    assert p.returncode == 0, p.stderr
    assert "older than" not in p.stderr, p.stderr
    return json.loads(p.stdout)

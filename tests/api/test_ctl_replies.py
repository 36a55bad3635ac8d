"""Commands that say what they did: a clamped `manual` says and logs the voltage applied, one
value drives every pump, the common options go before or after the command, several daemons
are told apart, replies show rounded figures, a reference is a number in the config as on the
API, the replay tables print plain on a terminal, $RIGD_LOG_DIR reaches config/lab.toml, and a
study with more plants keeps the first ones' results. Real processes, every wait bounded."""

import json
import os
import pty
import re
import signal
import subprocess
import time

from rigd.logs.parts import read_log

from support.api_daemon import RIGD, ROOT, Daemon, at

SETS = ("open_loop.until_s=0.0", "loop.progress_s=0")


def _ctl(d: Daemon, *args: str) -> subprocess.CompletedProcess:
    r = d.ctl(*args)
    assert r.returncode == 0, (args, r.stderr)
    return r


def test_a_clamped_manual_says_and_logs_what_the_pumps_get(tmp_path):
    with Daemon(tmp_path, *SETS) as d:
        d.wait_ready()
        text = _ctl(d, "manual", "13", "13").stdout
        rep = json.loads(_ctl(d, "manual", "13", "4", "--json").stdout)
        one = json.loads(_ctl(d, "manual", "5", "--json").stdout)
        _ctl(d, "stop")
        assert d.wait() == 0, d.err[-2000:]
    assert "u1 12 V, u2 12 V" in text and "pump 1 clamped: asked 13 V, gets 12 V (the pump " \
        "range 0 to 12 V)" in text and "pump 2 clamped" in text, text
    assert rep["u"] == [12.0, 4.0] and rep["clamped"] == [
        {"pump": 1, "asked": 13.0, "applied": 12.0, "range": [0.0, 12.0]}], rep
    assert one["u"] == [5.0, 5.0] and "clamped" not in one, one  # one value: every pump
    log = read_log(d.log)
    warned = [e for e in log.events if e[2] == "manual_clamped"]
    assert len(warned) == 2 and all(e[1] == "warning" for e in warned), warned
    assert any(e[0] == rep["t"] and "pump 1 asked 13 V, gets 12 V" in e[3] for e in warned)
    i = at(log, rep["t"])
    assert (log.samples["u1"][i], log.samples["u2"][i]) == (12.0, 4.0)
    i = at(log, one["t"])
    assert (log.samples["u1"][i], log.samples["u2"][i]) == (5.0, 5.0)


def test_common_options_after_the_command_and_rounded_replies(tmp_path):
    with Daemon(tmp_path, *SETS) as d:
        d.wait_ready()
        st = json.loads(_ctl(d, "status", "--json", "--timeout", "20").stdout)
        assert st["state"] == "running"
        sock = str(d.socket)
        ref = _ctl(d, "ref", "1", "8", "--socket", sock).stdout
        exact = json.loads(_ctl(d, "ref", "1", "9", "--json").stdout)
        both = d.ctl("--json", "status", "--json")
        _ctl(d, "stop")
        assert d.wait() == 0, d.err[-2000:]
    assert re.fullmatch(r"ok at t = \d+\.\d{3} s: tank 1, effective_s \d+\.\d{3}\n", ref), ref
    assert exact["effective_s"] == exact["t"]  # --json keeps every digit
    assert both.returncode == 0 and json.loads(both.stdout)["state"] == "running"


def test_several_daemons_are_listed_with_config_log_and_start(tmp_path):
    env = {**os.environ, "XDG_RUNTIME_DIR": str(tmp_path / "xdg")}
    (tmp_path / "xdg").mkdir(mode=0o700)
    procs = [subprocess.Popen([*RIGD, "run", "--duration", "120", "--set", "loop.clock=wall",
                               *[x for s in SETS for x in ("--set", s)], "--log",
                               str(tmp_path / f"{n}.mcap"), *extra], cwd=ROOT, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
             for n, extra in (("one", []), ("two", ["--config", "config/sim.toml"]))]
    try:
        socks = [tmp_path / "xdg" / "rigd" / f"{p.pid}.sock" for p in procs]
        end = time.monotonic() + 60
        while time.monotonic() < end and not all(s.exists() for s in socks):
            time.sleep(0.1)
        r = subprocess.run([*RIGD, "ctl", "status"], cwd=ROOT, env=env, capture_output=True,
                           text=True, timeout=60)
    finally:
        for p in procs:  # each in its own session: its group, whatever it started
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate(timeout=30)
    assert r.returncode == 3 and "several rigd daemons are running" in r.stderr, r.stderr
    lines = {int(m[1]): m[0] for m in re.finditer(r"--pid (\d+): [^\n]*", r.stderr)}
    assert set(lines) == {p.pid for p in procs}, r.stderr
    one, two = (lines[p.pid] for p in procs)
    assert f"log {tmp_path / 'one.mcap'}" in one and "config (default config)" in one, one
    assert f"log {tmp_path / 'two.mcap'}" in two and f"config {ROOT / 'config/sim.toml'}" in two
    assert re.search(r"started \d{4}-\d\d-\d\d \d\d:\d\d:\d\d", one), one


def _rigd(*args, cwd=ROOT, env=None, timeout=120):
    return subprocess.run([*RIGD, *args], cwd=cwd, env=env or os.environ, capture_output=True,
                          text=True, timeout=timeout)


def test_a_reference_is_a_number_in_the_config_as_on_the_api(tmp_path):
    cfg = tmp_path / "ref.toml"
    cfg.write_text("[reference]\ntank1 = 8.0\ntank2 = 6\n")
    r = _rigd("--config", str(cfg), "--duration", "5", "--log", str(tmp_path / "r.mcap"))
    assert r.returncode == 0, r.stderr
    s = read_log(tmp_path / "r.mcap").samples
    assert set(s["yr1"].tolist()) == {8.0} and set(s["yr2"].tolist()) == {6.0}
    bad = _rigd("check", "--set", "reference.tank1=80")
    assert bad.returncode == 2 and "reference.tank1: its value reach [80, 80]" in bad.stderr


def test_a_value_nested_too_deep_is_a_usage_error_before_any_daemon_is_asked():
    """100,000 nested [ (Python's TOML parser recurses) and 20 (past the request bound): one
    line, exit 2, no traceback (the value is parsed before any daemon is looked for)."""
    for text in ("[" * 100_000, "[" * 20 + "]" * 20):
        r = _rigd("ctl", "ref", "1", text, timeout=60)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
        assert r.stderr.strip() == "rigd ctl: [[[[[[[[[[[[[[[[[[[[...: nested deeper than 16 " \
            "arrays or tables"


def _on_a_terminal(argv: list[str], timeout_s: float = 180.0) -> str:
    """What argv prints with its stdout on a pseudo-terminal."""
    master, slave = pty.openpty()
    p = subprocess.Popen(argv, cwd=ROOT, stdout=slave, stderr=subprocess.DEVNULL)
    os.close(slave)
    out, end = b"", time.monotonic() + timeout_s
    try:
        while time.monotonic() < end:
            try:
                chunk = os.read(master, 1 << 16)
            except OSError:  # EIO: the child closed the terminal
                break
            if not chunk:
                break
            out += chunk
    finally:
        os.close(master)
        p.kill()
        p.wait(timeout=30)
    return out.decode(errors="replace")


def test_the_replay_tables_print_plain_on_a_terminal(tmp_path):
    log = tmp_path / "t.mcap"
    assert _rigd("--duration", "60", "--log", str(log)).returncode == 0
    for extra in (["--as", "pi"], [str(log)]):
        out = _on_a_terminal([*RIGD, "replay", str(log), *extra])
        head = next(ln for ln in out.splitlines() if ln.startswith("| "))
        assert "‖u1‖2 | max abs(u1) | ss_eRMS1" in head and "\\" not in out, out


def test_rigd_log_dir_reaches_the_lab_config(tmp_path):
    env = {**os.environ, "RIGD_LOG_DIR": str(tmp_path / "logs")}
    r = _rigd("check", "--config", "config/lab.toml", "--set", "driver.host=192.0.2.1",
              env=env)
    assert r.returncode == 0, r.stderr
    assert f'dir = "{tmp_path / "logs"}"' in r.stdout


STUDY = """[study]
base = "{base}"
set = ["rig.duration_s=45", "metrics.window_s=[40.0, 45.0]"]
[[grid]]
key = "controller.kind"
values = ["ablsmc"]
[random]
samples = {n}
seed = 5
[[random.vary]]
key = "driver.tanks[0].k_even"
dist = "uniform"
low = 0.9
high = 1.1
relative = true
"""


def test_more_plants_keep_the_first_plants_results(tmp_path):
    study = tmp_path / "s.toml"
    args = ["study", "--config", str(study), "--out", "out", "--jobs", "1", "--no-progress"]
    study.write_text(STUDY.format(base=ROOT / "config" / "sim.toml", n=2))
    assert _rigd(*args, cwd=tmp_path, timeout=300).returncode == 0
    runs = tmp_path / "out" / "runs"
    kept = {f.name: f.stat().st_mtime_ns for f in runs.glob("*.json")}
    assert len(kept) == 2
    study.write_text(STUDY.format(base=ROOT / "config" / "sim.toml", n=3))
    more = _rigd(*args, cwd=tmp_path, timeout=300)
    assert more.returncode == 0, more.stderr
    assert "3 runs, 2 already done, 1 to run" in more.stderr, more.stderr
    after = {f.name: f.stat().st_mtime_ns for f in runs.glob("*.json")}
    assert len(after) == 3 and all(after[n] == v for n, v in kept.items())
    study.write_text(STUDY.format(base=ROOT / "config" / "sim.toml", n=3).replace(
        "seed = 5", "seed = 6"))  # other plants: another study, refused
    other = _rigd(*args, cwd=tmp_path, timeout=300)
    assert other.returncode == 2 and "different study" in other.stderr, other.stderr

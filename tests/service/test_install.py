"""rigd as a lab installs it: a wheel built from the checkout (the build compiles the tick),
installed with pip into /opt/rigd as docs/service.md says, run from outside any checkout with
the compiled tick, and the systemd unit verified as shipped against that install.

/opt is a private tmpfs in a mount namespace of the test's own (`unshare --mount`, as root), so
the test touches nothing of the machine's. The wheel is installed without its dependencies,
which the test's venv lends through a .pth file: resolving them is pip's job and the editable
install of the same pyproject.toml does it; what is rigd's own here is the build and the install
layout."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "config" / "systemd" / "rigd.service"
VENV = "/opt/rigd"  # docs/service.md's install, the unit's ExecStart


def _tracked_tree(dst: Path) -> None:
    """The checkout's tracked files as they are now (a fresh clone's tree, with local edits)."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                           check=True).stdout.decode().split("\0")
    for f in filter(None, files):
        src = ROOT / f
        if src.is_file():
            (dst / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / f)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    if shutil.which("git") is None or shutil.which("unshare") is None:
        pytest.fail("git and unshare (util-linux) are needed to build and install the wheel")
    if os.geteuid() != 0:
        pytest.skip("the install into a private /opt needs root (a mount namespace)")
    src = tmp_path_factory.mktemp("src")
    _tracked_tree(src)
    if (ROOT / "build" / "cython").is_dir():  # the checkout's Cython output, newer than its
        shutil.copytree(ROOT / "build" / "cython", src / "build" / "cython")  # sources: reused
    out = tmp_path_factory.mktemp("wheel")
    # -O0: what is tested is that the build compiles and installs the tick, not how fast the
    # compiler's output runs (25 modules at -O3 took 3 min of the suite's 2 cores)
    env = {**os.environ, "CFLAGS": "-O0 -g0"}
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out),
                        str(src)], capture_output=True, text=True, timeout=1800, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    (whl,) = out.glob("rigd-*.whl")
    return whl


def test_the_wheel_holds_the_compiled_tick(wheel):
    import zipfile

    from rigd import accel

    names = zipfile.ZipFile(wheel).namelist()
    suffix = sysconfig.get_config_var("EXT_SUFFIX")
    for mod in accel.MODULES:
        path = mod.replace("rigd.drivers.", "rigd/drivers/").replace(".", "/")
        assert f"{path}{suffix}" in names, f"{mod} is not compiled in the wheel"
        assert f"{path}.py" in names  # the source beside it: RIGD_PURE=1 still works


def test_installed_in_opt_it_runs_compiled_and_the_unit_verifies_as_shipped(wheel, tmp_path):
    analyze = shutil.which("systemd-analyze")
    if analyze is None and os.environ.get("RIGD_REQUIRE_SYSTEMD") == "1":
        pytest.fail("RIGD_REQUIRE_SYSTEMD=1 but systemd-analyze is not installed")
    deps = sysconfig.get_paths()["purelib"]
    base = getattr(sys, "_base_executable", sys.executable)
    verify = f"{analyze} verify {UNIT}" if analyze else "true"
    script = f"""set -e
mount -t tmpfs -o size=512m rigd-opt /opt
{base} -m venv {VENV}
echo {deps} > "$({VENV}/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/deps.pth"
{VENV}/bin/python -m pip install -q --no-deps {wheel}
{verify}
cd {tmp_path}
{VENV}/bin/rigd --config {ROOT}/config/sim.toml --duration 30 --no-log --json
"""
    p = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c", script],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "Traceback" not in p.stderr and "older than" not in p.stderr, p.stderr
    summary = json.loads(p.stdout.splitlines()[-1])
    mods = summary["tick_modules"]
    assert mods["compiled"] > 0 and mods["source"] == 0, mods  # every tick module it ran
    assert summary["stop_reason"] == "completed" and summary["exit_code"] == 0
    if analyze is None:
        pytest.skip("systemd-analyze is not installed (Debian package systemd): the installed "
                    "rigd ran, the unit was not verified")

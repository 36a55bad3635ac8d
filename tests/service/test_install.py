"""rigd as a lab installs it: a wheel built from the checkout (the build copies set-up's
compiled tick where it was compiled from the sources as they are, and compiles any other
module: a stale extension never enters the wheel), installed with pip into /opt/rigd as
docs/service.md says, run from outside any checkout with the compiled tick, and the systemd
unit verified as shipped against that install.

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


def _built_tick(dst: Path) -> None:
    """The checkout's compiled tick as set-up left it: the extensions beside their sources and
    build/stamps, the notes of what each was compiled from (rigd/accel.py prebuilt())."""
    from rigd import accel

    for name in accel.MODULES:
        ext = accel.extension(name)
        if ext is not None:
            shutil.copy2(ext, dst / ext.relative_to(ROOT))
    if (ROOT / "build" / "stamps").is_dir():
        shutil.copytree(ROOT / "build" / "stamps", dst / "build" / "stamps")


def _build_wheel(src: Path, out: Path) -> Path:
    """pip's wheel of the tree at `src` (the build compiles the tick: setup.py)."""
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out),
                        str(src)], capture_output=True, text=True, timeout=1800)
    assert p.returncode == 0, p.stderr[-3000:]
    (whl,) = out.glob("rigd-*.whl")
    return whl


def _tree(tmp_path_factory, name: str) -> Path:
    if shutil.which("git") is None or shutil.which("unshare") is None:
        pytest.fail("git and unshare (util-linux) are needed to build and install the wheel")
    if os.geteuid() != 0:
        pytest.skip("the install into a private /opt needs root (a mount namespace)")
    src = tmp_path_factory.mktemp(name)
    _tracked_tree(src)
    _built_tick(src)
    return src


def _stem(mod: str) -> str:
    """Module `mod`'s path in the wheel, without a suffix."""
    return mod.replace(".", "/")


def _member(mod: str) -> str:
    """Module `mod`'s extension in the wheel."""
    return _stem(mod) + sysconfig.get_config_var("EXT_SUFFIX")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel of the checkout as it is (set-up's compiled tick copied where its sources are
    the ones set-up compiled, the others compiled: setup.py)."""
    return _build_wheel(_tree(tmp_path_factory, "src"), tmp_path_factory.mktemp("wheel"))


def test_the_wheel_holds_the_compiled_tick(wheel):
    import zipfile

    from rigd import accel

    names = zipfile.ZipFile(wheel).namelist()
    for mod in accel.MODULES:
        assert _member(mod) in names, f"{mod} is not compiled in the wheel"
        assert f"{_stem(mod)}.py" in names  # the source beside it: RIGD_PURE=1 still works


def test_a_stale_extension_is_compiled_again_and_the_others_are_set_ups(
        tmp_path_factory, tmp_path, compiled_tick):
    """No stale extension enters a wheel: the estimator's source edited after set-up compiled it
    (its mtime set back before the extension's: only the content tells) and open_loop's
    extension not the file set-up compiled (no build noted these bytes) are compiled again from
    the sources; every other module in the wheel is set-up's extension, byte for byte."""
    import zipfile

    from rigd import accel

    src = _tree(tmp_path_factory, "stale")
    edited, replaced = "rigd.control.estimator", "rigd.control.controllers.open_loop"
    py = src / accel.source(edited).relative_to(ROOT)
    py.write_text(py.read_text() + "\nSTALE_PROBE = 26  # after the build\n")
    then = (src / accel.extension(edited).relative_to(ROOT)).stat().st_mtime - 60
    os.utime(py, (then, then))
    with open(src / accel.extension(replaced).relative_to(ROOT), "ab") as f:
        f.write(b"\0")
    whl = _build_wheel(src, tmp_path_factory.mktemp("stale-wheel"))
    with zipfile.ZipFile(whl) as z:
        z.extractall(tmp_path / "w")
        for mod in accel.MODULES:
            ours = (src / accel.extension(mod).relative_to(ROOT)).read_bytes()
            same = z.read(_member(mod)) == ours
            how = "copied though stale" if same else "compiled again, not set-up's file"
            assert same == (mod not in (edited, replaced)), (
                f"{mod}: {how} (tools/setup.sh notes what it compiled in build/stamps)")
    probe = (f"import json, {edited} as e, {replaced} as o; "
             "print(json.dumps([e.__file__, e.STALE_PROBE, o.__file__]))")
    env = {**os.environ, "RIGD_PURE": "0", "PYTHONPATH": str(tmp_path / "w")}  # the wheel's rigd
    p = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True,
                       text=True, timeout=120, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    e_file, e_probe, o_file = json.loads(p.stdout)
    assert e_probe == 26  # the edited source is what the wheel's extension was compiled from
    assert e_file == str(tmp_path / "w" / _member(edited)), e_file
    assert o_file == str(tmp_path / "w" / _member(replaced)), o_file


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

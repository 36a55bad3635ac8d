"""Where `rigd emulate` publishes its device (real processes, a private path each): it may
replace only a dangling symlink or the one a dead emulator left; a regular file, a directory,
someone else's live symlink and a path a running emulator holds are refused with exit 2 and
left as they were. Serial DAQ, Modbus RTU and the SLCAN adapter alike; Modbus TCP's port too.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
from pathlib import Path

import pytest

from rigd.drivers.emulators.process import EmulatorProcess, hil_config, private_sets, rigd_args

ROOT = Path(__file__).resolve().parents[2]
PTY_NAMES = ["serial", "modbus-rtu", "can-slcan"]
LINK = {"serial": "daq", "modbus-rtu": "rtu", "can-slcan": "can"}  # private_sets' paths


def emulate(name: str, tmp: Path) -> subprocess.CompletedProcess:
    """`rigd emulate` that should refuse to start (a hang shows as a timeout, not a pass)."""
    args = rigd_args(["emulate"], hil_config(name), private_sets(name, str(tmp)))
    return subprocess.run(args + ["--duration", "20"], capture_output=True, text=True,
                          timeout=60, cwd=ROOT)


def serves_a_pty(link: Path) -> bool:
    return link.is_symlink() and os.readlink(link).startswith("/dev/pts/") and link.exists()


@pytest.mark.parametrize("name", PTY_NAMES)
@pytest.mark.parametrize("what", ["regular file", "directory"])
def test_an_existing_file_is_refused_and_kept(name, what, tmp_path):
    link = tmp_path / LINK[name]
    if what == "directory":
        link.mkdir()
        (link / "keep").write_text("mine")
    else:
        link.write_text("mine")
    out = emulate(name, tmp_path)
    assert out.returncode == 2, out.stdout + out.stderr
    assert f"{link} exists and is a {what}: not replaced" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr
    assert (link / "keep" if what == "directory" else link).read_text() == "mine"
    assert not (tmp_path / f"{LINK[name]}.lock").exists()  # nothing left behind


@pytest.mark.parametrize("name", PTY_NAMES)
def test_a_held_path_is_refused_until_its_emulator_dies(name, tmp_path):
    link = tmp_path / LINK[name]
    sets = private_sets(name, str(tmp_path))
    with EmulatorProcess(hil_config(name), sets) as first:
        target = os.readlink(link)
        out = emulate(name, tmp_path)
        assert out.returncode == 2, out.stdout + out.stderr
        assert (f"{link} is held by a running emulator (pid {first.proc.pid}: "
                in out.stderr), out.stderr
        assert os.readlink(link) == target and first.proc.poll() is None  # untouched
        first.stop(signal.SIGKILL)  # it leaves its symlink and lock file behind
        assert link.is_symlink()
    with EmulatorProcess(hil_config(name), sets) as again:  # the dead one's link is replaced
        assert serves_a_pty(link), os.readlink(link)
        assert again.proc.poll() is None
    assert not link.is_symlink() and not (tmp_path / f"{LINK[name]}.lock").exists()


@pytest.mark.parametrize("name", PTY_NAMES)
def test_only_a_dangling_symlink_is_replaced(name, tmp_path):
    link = tmp_path / LINK[name]
    theirs = tmp_path / "theirs"
    theirs.write_text("mine")
    link.symlink_to(theirs)
    out = emulate(name, tmp_path)
    assert out.returncode == 2, out.stdout + out.stderr
    assert f"{link} is a symlink to {theirs} that no rigd emulator published" in out.stderr
    assert os.readlink(link) == str(theirs) and theirs.read_text() == "mine"
    link.unlink()
    link.symlink_to(tmp_path / "gone")  # dangling: nothing lives there
    with EmulatorProcess(hil_config(name), private_sets(name, str(tmp_path))):
        assert serves_a_pty(link)


def test_a_tcp_port_in_use_is_refused(tmp_path):
    sets = private_sets("modbus-tcp", str(tmp_path))
    port = int(sets[0].split("=")[1])
    with socket.socket() as other:
        other.bind(("127.0.0.1", port))
        other.listen()
        out = subprocess.run(rigd_args(["emulate"], hil_config("modbus-tcp"), sets)
                             + ["--duration", "20"], capture_output=True, text=True,
                             timeout=60, cwd=ROOT)
    assert out.returncode == 2, out.stdout + out.stderr
    assert f"tcp 127.0.0.1:{port}: Address already in use" in out.stderr, out.stderr

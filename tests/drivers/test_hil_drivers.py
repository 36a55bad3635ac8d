"""HIL: the whole daemon (`rigd --config config/hil-*.toml`, wall clock) against each device
emulator over its real protocol stack, then the same scenario on the in-process sim driver.
The serial DAQ twice: the Python emulator and the real firmware on simavr (hil-firmware.toml).
CAN twice: on the virtual bus with the node beside the daemon in one process (`rigd emulate
--run`, hil-can.toml as shipped), and across processes through python-can's slcan interface
and an emulated SLCAN adapter (pty).

Scenario (the shipped configs): steps 0 -> 3 cm (tank 1) and 0 -> 2 cm (tank 2) at 1 s, 6 s.
Bounds: after settling (3-6 s) RMS tracking error < 0.05 cm per tank; against the sim driver,
the pump effort sqrt(int u^2 dt) within 5 % and the settled RMS error within 0.03 cm. Each
run's MCAP log replays (`rigd replay LOG --json`) to the live run's summary, exit code included.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from support.logs import comparable

from rigd.drivers.emulators.process import EmulatorProcess, hil_config, private_sets, rigd_args
from rigd.config import load
from rigd.run import execute
from rigd.summary import summarise

ROOT = Path(__file__).resolve().parents[2]
NAMES = ["serial", "firmware", "modbus-tcp", "modbus-rtu", "can", "can-slcan"]
TRACK_CM = 0.05
EFFORT_REL = 0.05
SIM_CM = 0.03
# the firmware's plant runs on the MCU's clock: when a loaded machine starves simavr by more
# than ten periods, the plant the daemon saw ran slower than the sim twin's (a 40 ms hiccup,
# as a quiet CI run shows, leaves the run's figures alone)
MCU_LAG_S = 0.1


def run_daemon(cfg: str, sets: list[str], timeout: float = 60.0) -> subprocess.CompletedProcess:
    args = rigd_args([], cfg, sets) + ["--json"]
    return subprocess.run(args, capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def sim_twin(cfg_path: str, sets: list[str]) -> dict:
    """The same scenario on the in-process sim driver (the emulator's plant; the firmware's
    with its ADC's quantisation), virtual clock."""
    cfg = load(cfg_path, sets)
    emu = cfg.emulator
    plant = emu.firmware.sim_equivalent(emu.plant) if emu.device == "firmware" else emu.plant
    cfg = cfg.model_copy(update={"driver": plant,
                                 "loop": cfg.loop.model_copy(update={"clock": "virtual"})})
    _, res = execute(cfg, progress=False, handle_signals=False)
    return summarise(cfg, res)


def mcu_lag_s(emu_log: str) -> float:
    """How far the firmware emulator's MCU fell behind the wall clock (its stop line)."""
    m = re.search(r"fell behind the wall clock by ([0-9.]+) ms", emu_log)
    assert m, emu_log
    return float(m.group(1)) / 1e3


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.quiet) if n == "firmware"
                                  else n for n in NAMES])  # simavr keeps the MCU's time: alone
def test_hil_run_tracks_and_matches_sim(name: str, tmp_path: Path, request) -> None:
    if name == "firmware":  # the compiled tools/rigdaq on simavr (config/hil-firmware.toml)
        request.getfixturevalue("firmware_build")
    cfg = hil_config(name)
    log = tmp_path / "hil.mcap"
    sets = private_sets(name, str(tmp_path)) + [f"log.path='{log}'"]
    if name == "can":  # the virtual bus is per process: the node and the daemon in one
        out = subprocess.run(rigd_args(["emulate"], cfg, sets) + ["--run", "--json"],
                             capture_output=True, text=True, timeout=60, cwd=ROOT)
        emu_log = out.stderr
    else:
        with EmulatorProcess(cfg, sets) as emu:
            out = run_daemon(cfg, sets)
        emu_log = emu.output
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert s["stop_reason"] == "completed"
    assert s["ticks"] + s["skipped_ticks"] >= 0.95 * s["rate_hz"] * 6.0, s  # ran to the end
    first = "first bytes from the host" if name == "firmware" else "first command"
    assert first in emu_log and "stopped" in emu_log, emu_log
    replay = subprocess.run([sys.executable, "-m", "rigd", "replay", str(log), "--json"],
                            capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert replay.returncode == 0, replay.stderr
    replayed = json.loads(replay.stdout)
    assert comparable(replayed) == comparable(s)  # exit_code and stop_reason among them
    twin = sim_twin(cfg, sets + ["log.enabled=false"])
    lag_s = mcu_lag_s(emu_log) if name == "firmware" else 0.0
    for hil, ref in zip(s["tanks"], twin["tanks"]):
        assert hil["ss_erms"] < TRACK_CM, (name, hil)
        if lag_s > MCU_LAG_S:  # a starved simavr ran the plant slow: not the twin's plant
            warnings.warn(f"{name}: the MCU fell {lag_s * 1e3:.0f} ms behind the wall clock "
                          f"(machine load); the comparison with the sim twin is left out")
            continue
        assert abs(hil["ss_erms"] - ref["ss_erms"]) < SIM_CM, (name, hil, ref)
        assert abs(hil["u_energy"] - ref["u_energy"]) <= EFFORT_REL * ref["u_energy"], \
            (name, hil["u_energy"], ref["u_energy"])
    # after the run the daemon left the device's pumps at 0 V itself (not its watchdog)
    assert "pumps [0.000, 0.000] V (zeroed by host)" in emu_log, emu_log


def test_lab_register_map_runs_against_the_emulated_module():
    """config/lab.toml's ADAM-6024 map (fc 3 at 0-1, fc 16 at 10-11), served on 127.0.0.1."""
    from rigd.drivers.emulators import make
    from rigd.drivers.emulators.process import free_port

    cfg = load(ROOT / "config" / "lab.toml",
               ['driver.host="127.0.0.1"', f"driver.port={free_port()}", "log.enabled=false",
                "rig.duration_s=1.5", "loop.progress_s=0"])
    lines: list[str] = []
    emu = make(cfg.driver, 2, log=lines.append, emulator=cfg.emulator)
    emu.start()
    try:
        _, res = execute(cfg, progress=False, handle_signals=False)
    finally:
        emu.stop()
    assert res.exit_code == 0, res.stop_reason
    assert emu.rig.commands >= res.ticks > 0, lines  # every tick wrote the AO registers
    # 1.5 s at 100 Hz: each period ticked or was skipped and counted (a loaded machine skips)
    assert res.ticks + res.skipped_ticks >= 140, (res.ticks, res.skipped_ticks)
    # open loop until 40 s: 0.9234 V on both pumps reached the module through the map
    assert any("first command [0.923, 0.923] V" in line for line in lines), lines

"""`rigd calibrate` as a real process against the Modbus TCP and serial DAQ emulators (each a
`rigd emulate` process, on loopback / a pty), the test playing the operator from stdin: the
ruler and the voltmeter are the emulator's meter (SIGUSR1), a fill is `pump V S`. The emulator
runs a calibration other than the config's (its own truth); the fitted tables must recover it
within 1 % (gain, and offset over the channel's span), --write must put them into the config
with its comments kept, and every way out leaves the pumps at 0 V with its exit code."""

from __future__ import annotations

import re
import shutil
import signal
import subprocess
import tomllib
from pathlib import Path

import pytest

from rigd.config import load
from rigd.drivers.emulators.process import EmulatorProcess, free_port, rigd_args
from support.calibrate import Session, meter, operate

ROOT = Path(__file__).resolve().parents[2]
TOL = 0.01
SPAN = {"levels": 30.0, "pumps": 12.0}  # cm, V: an offset's error is over the channel's span
SHUT = "driver.emulator.plant.tanks=[{k_odd=-1e-9, h0=4.0}, {k_odd=-1e-9, h0=6.0}]"
TRUTH = {  # the emulated device's calibration, not the config's
    "levels": [(0.0005, -0.8), (0.00042, 0.5)],
    "pumps": [(0.0031, -0.15), (0.0027, -0.1)],  # at raw 0 no pump creeps
}
SERIAL_TRUTH = {"levels": [(0.0078, -0.5), (0.0069, 0.3)],
                "pumps": [(0.0032, -0.1), (0.0027, -0.2)]}


def truth_sets(truth: dict) -> list[str]:
    return [f"driver.{kind}[{i}].{key}={v}" for kind, chans in truth.items()
            for i, pair in enumerate(chans) for key, v in zip(("gain", "offset"), pair)]


def check_recovered(tables: dict, truth: dict, said: list[str] = ()) -> None:
    for kind, chans in truth.items():
        for i, (gain, offset) in enumerate(chans):
            got = tables["driver"][kind][i]
            assert abs(got["gain"] - gain) <= TOL * abs(gain), (kind, i, got, gain, *said)
            assert abs(got["offset"] - offset) <= TOL * SPAN[kind], (kind, i, got, offset,
                                                                     *said)


@pytest.fixture
def lab(tmp_path):
    cfg = tmp_path / "lab.toml"
    shutil.copy(ROOT / "config" / "lab.toml", cfg)
    port = free_port()
    return cfg, [f"driver.host=127.0.0.1", f"driver.port={port}", "driver.timeout_s=0.25"]


def test_modbus_recovers_the_emulators_calibration_and_writes_it(lab):
    cfg, sets = lab
    before = cfg.read_text()
    with EmulatorProcess(str(cfg), [*sets, SHUT, *truth_sets(TRUTH)]) as emu:
        s = Session(str(cfg), sets, "--samples", "5", "--yes", "--write")
        operate(s, emu)
        rc, out = s.finish()
    assert rc == 0, "".join(s.err)
    check_recovered(tomllib.loads(out), TRUTH, s.err + emu.lines)
    assert "pumps [0.000, 0.000] V (zeroed by host)" in emu.output, emu.output
    text = cfg.read_text()  # written: the fitted values, the rest of the file and comments kept
    fitted = load(cfg, sets[:1]).driver
    check_recovered({"driver": {k: [c.model_dump() for c in getattr(fitted, k)]
                                for k in ("levels", "pumps")}}, TRUTH)
    assert text.count("# rigd calibrate ") == 8 and "was 0.000457771: 30 cm / 65535" in text
    strip = re.compile(r"^(gain|offset) = .*\n", re.M)
    assert strip.sub("", text) == strip.sub("", before)


def test_serial_recovers_the_emulators_calibration(tmp_path):
    cfg = str(ROOT / "config" / "hil-serial.toml")
    sets = [f'driver.port="{tmp_path}/daq"']
    with EmulatorProcess(cfg, [*sets, SHUT, *truth_sets(SERIAL_TRUTH)]) as emu:
        s = Session(cfg, sets, "--samples", "5", "--yes")
        operate(s, emu)
        rc, out = s.finish()
    assert rc == 0, "".join(s.err)
    check_recovered(tomllib.loads(out), SERIAL_TRUTH, s.err + emu.lines)
    assert "not written" in "".join(s.err)
    assert "pumps [0.000, 0.000] V (zeroed by host)" in emu.output, emu.output


def calibrate_once(cfg, sets, *extra, stdin="", timeout=60):
    return subprocess.run(rigd_args(["calibrate"], str(cfg), sets) + list(extra), input=stdin,
                          capture_output=True, text=True, timeout=timeout)


BAD_ANSWERS = [
    ("abc\n", "stdin line 1 ('abc'): not a number of cm"),
    ("4\n", "stdin ended before the answer to: tank 1, level 2 of 2"),
    ("pump 99 1\n", "volts must be in [0, 12]"),
    ("nan\n", "cm must be in [-10, 100]"),
    ("1e400\n", "cm must be in [-10, 100]"),
    ("pump 5 inf\n", "seconds must be in [0, 600]"),
    ("\x1b[2J" + "9" * 5000 + "\n", "('\\x1b[2J" + "9" * 30 + "...'): not a number"),
    ("4\n4.5\n", "the two points are 0.5 apart, less than 1"),
]


def test_bad_answers_are_one_line_exit_2_pumps_at_0_v(lab):
    cfg, sets = lab
    before = cfg.read_text()
    with EmulatorProcess(str(cfg), [*sets, SHUT]) as emu:  # one device for every script
        for stdin, said in BAD_ANSWERS:
            r = calibrate_once(cfg, sets, "--samples", "3", "--write", stdin=stdin)
            assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
            assert said in r.stderr.splitlines()[-1] and r.stdout == "", r.stderr
    assert cfg.read_text() == before
    assert "pumps on" not in emu.output, emu.output  # no bad answer ran a pump


@pytest.mark.parametrize("extra, said", [
    (["--samples", "0"], "--samples '0': must be a whole number in [1, 10000]"),
    (["--pump-v", "2"], "--pump-v '2': expected two voltages"),
    (["--pump-v", "2,nan"], "within the pumps' [lo, hi] ([0, 12] V)"),
    (["--pump-v", "2,2.1"], "at least 0.5 V apart"),
])
def test_bad_options_are_refused_before_the_device(lab, extra, said):
    cfg, sets = lab  # no emulator: nothing is opened
    r = calibrate_once(cfg, sets, *extra)
    assert r.returncode == 2 and said in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_a_link_fault_exits_3_and_a_high_level_4(lab):
    cfg, sets = lab
    silent = 'driver.emulator.fault={mode="silent", after_s=0.5}'
    with EmulatorProcess(str(cfg), [*sets, SHUT, silent]):  # the fault while a human thinks
        s = Session(str(cfg), sets, "--samples", "3")
        assert s.question().startswith("tank 1, level 1 of 2")
        rc, _ = s.finish(close=False)
    assert rc == 3 and "driver fault (timeout)" in s.err[-1], s.err
    assert "Traceback" not in "".join(s.err)
    with EmulatorProcess(str(cfg), [*sets, SHUT]) as emu:  # overfilled: the guard stops it
        r = calibrate_once(cfg, [*sets, "safety.level_high=16"], "--samples", "3",
                           stdin="4\npump 12 30\n")
    assert r.returncode == 4 and "safety trip (level_high): tank 1 at 16." in r.stderr, r.stderr
    assert "(zeroed by host)" in emu.output, emu.output


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 130),
                                       (signal.SIGKILL, -9)])
def test_a_signal_mid_fill_stops_the_pump_and_writes_nothing(lab, sig, code):
    cfg, sets = lab
    before = cfg.read_text()
    with EmulatorProcess(str(cfg), [*sets, SHUT]) as emu:
        s = Session(str(cfg), sets, "--samples", "3", "--write")
        s.question()
        s.answer("4")
        s.question()
        s.answer("pump 5 60")
        assert emu.wait_for("pumps on", 30), emu.output
        s.proc.send_signal(sig)
        rc, out = s.finish()
        if sig == signal.SIGKILL:
            assert emu.wait_for("watchdog:", 30), emu.output
        meter_after = meter(emu)
    assert rc == code and out == "" and "Traceback" not in "".join(s.err), s.err
    if sig == signal.SIGKILL:  # no way out of its own: the device's watchdog zeroes the pump
        assert emu.wait_for("(zeroed by watchdog)", 0) or emu.wait_for("watchdog:", 30), \
            emu.output
    else:
        assert "nothing written" in s.err[-1] and "(zeroed by host)" in emu.output, emu.output
    assert meter_after[1] == [0.0, 0.0], emu.output
    assert cfg.read_text() == before


def test_a_driver_without_channels_is_refused():
    r = subprocess.run(rigd_args(["calibrate"], str(ROOT / "config" / "sim.toml")),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "driver kind 'sim' has no" in r.stderr, r.stderr


FITTED = {"levels": [{"fc": 3, "address": a, "type": "uint16", "gain": 0.0005, "offset": -0.8,
                      "lo": -1.0, "hi": 31.0} for a in (0, 1)],
          "pumps": [{"fc": 16, "address": a, "type": "uint16", "gain": 0.003, "offset": 0.1,
                     "lo": 0.0, "hi": 12.0} for a in (10, 11)]}


def test_write_edits_in_place_appends_to_an_extending_file_and_refuses_inline(tmp_path):
    from rigd.calibrate.write import WriteError, write

    for f in ("lab.toml", "lab-step.toml"):
        shutil.copy(ROOT / "config" / f, tmp_path / f)
    (tmp_path / "link.toml").symlink_to(tmp_path / "lab.toml")
    assert write(str(tmp_path / "link.toml"), FITTED, 1 << 20) == str(tmp_path / "lab.toml")
    assert (tmp_path / "link.toml").is_symlink()  # the target edited, the link kept
    lab = load(tmp_path / "lab.toml", HOST).driver
    assert [c.gain for c in lab.levels] == [0.0005] * 2 and lab.pumps[1].offset == 0.1
    write(str(tmp_path / "lab-step.toml"), {k: [{**c, "gain": 0.0006} for c in v]
                                            for k, v in FITTED.items()}, 1 << 20)
    step = load(tmp_path / "lab-step.toml", HOST).driver  # its own tables, over lab.toml's
    assert [c.gain for c in step.levels + step.pumps] == [0.0006] * 4
    assert (tmp_path / "lab-step.toml").read_text().startswith("# The lab's step test")
    serial = tmp_path / "serial.toml"
    shutil.copy(ROOT / "config" / "hil-serial.toml", serial)
    with pytest.raises(WriteError, match="serial.toml: not written: it gives driver.levels as "
                                         "an inline array"):
        write(str(serial), FITTED, 1 << 20)


HOST = ["driver.host=127.0.0.1"]

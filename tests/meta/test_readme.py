"""The README's lab quick start runs as written, with its log paths: every `rigd` command of
its steps, taken from README.md itself (its sh blocks and inline commands, in order), on the
simulated rig: the test stands in for the user at step 2 (filling in `lab.toml`'s [driver])
with the simulated rig and the virtual clock, and keeps the rest of the template, split logs
(`split_s = 3600`) included; `lab-step.toml` and `lab-identify.toml` extend it as shipped. A
run the README leaves without an end gets `--duration`; the live-only commands (`rigd
emulate`, `rigd ctl`) are left to the tests of those. Then step 3's rehearsal: the same
commands against `rigd emulate` on the template's own register map, the one edit being the
two `--set`s of the driver's address. Real processes, each bounded; no hardware."""

import glob
import json
import os
import re
import tomllib
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
LIVE = ("rigd emulate", "rigd ctl")  # a rehearsal on the emulated module; live commands
LIVE_ONLY = (*LIVE, "rigd calibrate")  # and what asks an operator: no simulated rig for those
UNBOUNDED_S = "120"  # the --duration given to a README run that runs until stopped
LAB_FILES = ("lab.toml", "lab-step.toml", "lab-identify.toml")


def section(text: str, title: str) -> str:
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 1)
    return text[start:end if end > 0 else None]


def commands(text: str, left_out: tuple[str, ...] = LIVE_ONLY) -> list[str]:
    """The shell commands of a README section, in order: each line of a ```sh block
    (backslash continuations joined, comments dropped) and each inline `rigd ...` or `cp ...`;
    an inline `--option` right after a `rigd replay` command is that command with it."""
    out: list[str] = []
    for m in re.finditer(r"```sh\n(.*?)```|`([^`\n]+)`", text, re.S):
        if m.group(1) is not None:
            joined = re.sub(r"\\\n\s*", " ", m.group(1))
            out += [shlex.join(shlex.split(line, comments=True)) for line in joined.splitlines()
                    if line.strip()]
        elif m.group(2).startswith(("rigd ", "cp ")):
            out.append(m.group(2))
        elif m.group(2).startswith("--") and out and out[-1].startswith("rigd replay "):
            out.append(f"{out[-1].split(' --')[0]} {m.group(2)}")
    return [c for c in out if c and not c.startswith(left_out)]


def simulated(lab: Path) -> None:
    """Step 2 done for the simulated rig: [driver] is the simulated rig with the valve shut
    (step 4 says so), the loop on the virtual clock; every other key as the template has it,
    but the way out's deadline: on the virtual clock the loop runs far ahead of the log writer
    (nice 10), which a loaded machine can starve for longer than the 10 s default."""
    text = lab.read_text()
    text = text[:text.index("\n[driver]\n")] + '\n[driver]\nkind = "sim"\n\n' \
        '[driver.coupling]\nmode = "off"\n'
    text = text.replace("ramp_down_s = 1.0", "ramp_down_s = 1.0\nshutdown_s = 60.0", 1)
    assert "shutdown_s = 60.0" in text and 'clock = "wall"' in text
    lab.write_text(text.replace('clock = "wall"', 'clock = "virtual"', 1))


def argv(cmd: str, cwd: Path) -> list[str]:
    words = shlex.split(cmd)
    if words[0] == "cp":  # the shell's glob, as the user's shell expands it
        return ["cp", *(w for a in words[1:] for w in sorted(
            glob.glob(a, root_dir=cwd)) or [a])]
    if words[0] == "rigd":
        words = [sys.executable, "-m", "rigd", *words[1:]]
        runs = "--log" in words  # a run without an end names its log (lab.toml runs forever)
        if runs and "--duration" not in words:
            words += ["--duration", UNBOUNDED_S]
    return words


def log_of(cmd: str, cwd: Path) -> str | None:
    """The log a README run names (`--log runs/x.mcap`, else its config's log.path), without
    .mcap; None for a command that is not a run."""
    words = shlex.split(cmd)
    if words[0] != "rigd" or not words[1].startswith("-"):
        return None
    if "--log" in words:
        return words[words.index("--log") + 1].removesuffix(".mcap")
    raw = tomllib.loads((cwd / words[words.index("--config") + 1]).read_text())
    return raw["log"]["path"].removesuffix(".mcap")


def test_the_readme_names_its_log_path_commands():
    cmds = commands(section(README.read_text(), "Lab quick start"))
    want = ["cp config/lab*.toml .", "rigd check --config lab.toml",
            "rigd --config lab-step.toml", "rigd --config lab-identify.toml",
            "rigd identify runs/id.mcap", "rigd replay runs/pi.mcap",
            "rigd replay runs/pi.mcap --plot runs/pi.png"]
    assert all(w in cmds for w in want) and cmds[0] == want[0], cmds
    assert [log_of(c, ROOT / "config") for c in want[2:4]] == ["runs/step", "runs/id"]


@pytest.mark.skipif(shutil.which("cp") is None, reason="needs cp")
def test_the_lab_quick_start_runs_as_written(tmp_path):
    shutil.copytree(ROOT / "config", tmp_path / "config")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RIGD_LOG_DIR": "runs"}
    done = []
    for cmd in commands(section(README.read_text(), "Lab quick start")):
        r = subprocess.run(argv(cmd, tmp_path), cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=300)
        assert r.returncode == 0 and "Traceback" not in r.stderr, f"{cmd}\n{r.stderr[-2000:]}"
        if cmd.startswith("cp "):
            assert all((tmp_path / f).is_file() for f in LAB_FILES), cmd
            simulated(tmp_path / "lab.toml")
        log = log_of(cmd, tmp_path)
        if log:  # a split log, said where it is at the start and in the summary
            where = f"{log}/"
            assert f"rigd: logging to {where}" in r.stderr.splitlines(), r.stderr
            assert f"log: {where}" in r.stdout.splitlines(), r.stdout
            assert (tmp_path / where / f"{Path(log).name}-00000.mcap").is_file()
        if cmd.startswith("rigd identify"):
            assert "[model]" in r.stdout, r.stdout
        if cmd == "rigd replay runs/pi.mcap":
            assert re.search(r"^rigd run: .*\bpi \d", r.stdout, re.M) and "log: runs/pi/" in r.stdout, r.stdout
        done.append(cmd)
    outputs = ("runs/pi.png", "runs/pi.csv", "runs/pi.rrd")
    assert all((tmp_path / f).stat().st_size > 0 for f in outputs), done


def test_the_live_session_runs_as_written(tmp_path):
    """The README's live session, its sh block line by line: the daemon (terminal 1) on the
    simulated rig, then each `rigd ctl` command (terminal 2) against it, finding its socket by
    itself; what the README says of them: the open-loop phase, the held ramp, the switch, the
    stop's summary naming the laws that ran."""
    block = re.search(r"```sh\n(.*?)```", section(README.read_text(), "A live session"), re.S)
    cmds = [shlex.split(line, comments=True) for line in block.group(1).splitlines()]
    daemon, *ctl = [c for c in cmds if c]
    assert daemon[:2] == ["rigd", "run"] and all(c[:2] == ["rigd", "ctl"] for c in ctl)
    xdg, work = tmp_path / "xdg", tmp_path / "work"
    xdg.mkdir(mode=0o700)
    work.mkdir()
    env = {**os.environ, "XDG_RUNTIME_DIR": str(xdg)}  # this test's daemon alone
    p = subprocess.Popen([sys.executable, "-m", "rigd", *daemon[1:]], cwd=work, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        sock = xdg / "rigd" / f"{p.pid}.sock"
        for _ in range(600):
            if sock.exists() or p.poll() is not None:
                break
            time.sleep(0.05)
        assert sock.exists(), p.communicate(timeout=30)[1][-2000:]
        said = {}
        for c in ctl:
            r = subprocess.run([sys.executable, "-m", "rigd", *c[1:]], cwd=work, env=env,
                               capture_output=True, text=True, timeout=60)
            assert r.returncode == 0 and "Traceback" not in r.stderr, (c, r.stderr)
            said[c[2]] = r.stdout
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err[-2000:]
    assert "phase: open loop until 40 s, then ablsmc" in said["status"], said["status"]
    assert "held at" in said["ref"] and "when the loop closes" in said["ref"], said["ref"]
    assert re.search(r"^rigd run: open loop 0\.0-\d", out, re.M), out[-2000:]
    assert "open loop (pi next) " in out.splitlines()[0], out.splitlines()[0]  # switched early


REHEARSAL_S = "6"  # each rehearsed run's --duration: wall clock, on the emulator's own time
ALLOWANCE = ("driver.timeout_s=0.25",)  # the template's 50 ms per request, on a loaded 2-core VM


def test_the_rehearsal_runs_the_steps_against_the_emulated_module(tmp_path):
    """Step 3 as the README says it: `rigd emulate` on lab.toml with the driver's address set
    to 127.0.0.1 (a free port: tests run side by side), then the check, the calibration
    (answered from the emulator's ruler and voltmeter, as tests/cli/test_calibrate.py does) and
    the step and identification runs with the same two `--set`s, on the wall clock against
    the emulated ADAM-6024 map: each completes, the calibration written into lab.toml, the
    runs with the template's law and voltages on the pumps."""
    from support.calibrate import Session, operate

    from rigd.drivers.emulators.process import EmulatorProcess, free_port

    text = section(README.read_text(), "Lab quick start")
    emulate = shlex.split(re.search(r"`(rigd emulate [^`]*?) &`", text).group(1))
    port = str(free_port())
    sets = [w.replace("15020", port) for w in emulate[emulate.index("--set"):]]
    assert sets == ["--set", "driver.host=127.0.0.1", "--set", f"driver.port={port}"], emulate
    for f in LAB_FILES:
        shutil.copy(ROOT / "config" / f, tmp_path / f)
    before = (tmp_path / "lab.toml").read_text()
    steps = [c for c in commands(text, LIVE) if c.startswith(("rigd check", "rigd calibrate"))
             or (log_of(c, tmp_path) and "lab-" in c)]
    assert [c.split()[1] for c in steps] == ["check", "calibrate", "--config", "--config"], steps
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RIGD_LOG_DIR": "runs"}
    allowance = [a for s in ALLOWANCE for a in ("--set", s)]
    with EmulatorProcess(str(tmp_path / emulate[3]), sets[1::2]) as emu:
        for cmd in steps:
            if cmd.startswith("rigd calibrate"):
                words = shlex.split(cmd)[1:]
                s = Session(str(tmp_path / "lab.toml"), [*sets[1::2], *ALLOWANCE],
                            *words[3:])
                operate(s, emu)
                rc, out = s.finish()
                assert rc == 0 and "[[driver.levels]]" in out, "".join(s.err)
                assert "wrote the tables into" in s.err[-1], s.err
                continue
            extra = [] if "check" in cmd else ["--duration", REHEARSAL_S, "--json", *allowance]
            r = subprocess.run([*argv(cmd, tmp_path), *sets, *extra], cwd=tmp_path, env=env,
                               capture_output=True, text=True, timeout=120)
            assert r.returncode == 0 and "Traceback" not in r.stderr, f"{cmd}\n{r.stderr[-2000:]}"
            if "check" in cmd:
                assert 'host = "127.0.0.1"' in r.stdout, r.stdout
                continue
            s = json.loads(r.stdout)
            assert s["stop_reason"] == "completed" and s["controller"] == "open_loop", s
            peaks = [t["u_max"] for t in s["tanks"]]
            if "step" in cmd:  # both pumps stepped to 3 V at 5 s
                assert peaks == [3.0, 3.0], peaks
            else:  # PRBS between 1 and 4 V from the start
                assert all(1.0 <= p <= 4.0 for p in peaks) and s["tanks"][0]["u_tv"] > 0, s
            assert (tmp_path / log_of(cmd, tmp_path) / (
                Path(log_of(cmd, tmp_path)).name + "-00000.mcap")).is_file()
    assert "pumps [0.000, 0.000] V (zeroed by host)" in emu.output, emu.output
    after = (tmp_path / "lab.toml").read_text()
    assert after != before and after.count("# rigd calibrate ") == 8, after

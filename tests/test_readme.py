"""The README's lab quick start runs as written, with its log paths: every `rigd` command of
its steps, taken from README.md itself (its sh blocks and inline commands, in order), on the
simulated rig: the test stands in for the user at step 2 (filling in `lab.toml`'s [driver])
with the simulated rig and the virtual clock, and keeps the rest of the template, split logs
(`split_s = 3600`) included. A run the README leaves without an end gets `--duration`; the
live-only commands (`rigd emulate`, `rigd ctl`) are left to the tests of those. Real
processes, each bounded; no network, no hardware."""

import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
LIVE_ONLY = ("rigd emulate", "rigd ctl")  # a rehearsal on the emulated module; live commands
UNBOUNDED_S = "120"  # the --duration given to a README run that runs until stopped


def section(text: str, title: str) -> str:
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 1)
    return text[start:end if end > 0 else None]


def commands(text: str) -> list[str]:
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
    return [c for c in out if c and not c.startswith(LIVE_ONLY)]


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


def argv(cmd: str) -> list[str]:
    words = shlex.split(cmd)
    if words[0] == "rigd":
        words = [sys.executable, "-m", "rigd", *words[1:]]
        runs = "--log" in words  # a run: the README's steps all name their log
        if runs and "--duration" not in words:
            words += ["--duration", UNBOUNDED_S]
    return words


def test_the_readme_names_its_log_path_commands():
    cmds = commands(section(README.read_text(), "Lab quick start"))
    want = ["rigd check --config lab.toml", "rigd identify runs/id.mcap",
            "rigd replay runs/pi.mcap", "rigd replay runs/pi.mcap --plot runs/pi.png"]
    assert all(w in cmds for w in want), cmds
    assert [c for c in cmds if "--log runs/" in c] and cmds[0].startswith("cp "), cmds


@pytest.mark.skipif(shutil.which("cp") is None, reason="needs cp")
def test_the_lab_quick_start_runs_as_written(tmp_path):
    shutil.copytree(ROOT / "config", tmp_path / "config")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RIGD_LOG_DIR": "runs"}
    done = []
    for cmd in commands(section(README.read_text(), "Lab quick start")):
        r = subprocess.run(argv(cmd), cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=300)
        assert r.returncode == 0 and "Traceback" not in r.stderr, f"{cmd}\n{r.stderr[-2000:]}"
        if cmd.startswith("cp "):
            simulated(tmp_path / "lab.toml")
        m = re.search(r"--log (runs/(\w+))\.mcap", cmd)
        if m:  # a split log, said where it is at the start and in the summary
            where = f"{m.group(1)}/"
            assert f"rigd: logging to {where}" in r.stderr.splitlines(), r.stderr
            assert f"log: {where}" in r.stdout.splitlines(), r.stdout
            assert (tmp_path / where / f"{m.group(2)}-00000.mcap").is_file()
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

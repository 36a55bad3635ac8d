"""CLI misuse: a usage error on stderr, exit code 2, no traceback, no driver touched."""

import subprocess
import sys
from pathlib import Path

import pytest

from rigd import cli

ROOT = Path(__file__).resolve().parents[2]

MISUSE = [
    ["--bogus"], ["frobnicate"], ["run", "--duration", "abc"], ["run", "--duration", "-1"],
    ["run", "--duration", "nan"], ["run", "--set", "novalue"], ["run", "--set", "=3"],
    ["run", "--set", "rig..tanks=2"], ["run", "--set", "rig.tanks=7"],
    ["run", "--set", "safety.policy=pray"], ["check", "--config"],
    ["run", "--config", "/nonexistent/rigd.toml"], ["run", "--config", str(ROOT)],
    ["run", "--rerun", "bogus"], ["run", "--log"], ["replay"], ["recover", "x.mcap"],
    ["identify"], ["replay", "/nonexistent/log.mcap"], ["emulate", "--set", "loop.rate_hz=0"],
]


@pytest.mark.parametrize("argv", MISUSE, ids=[" ".join(a) or "-" for a in MISUSE])
def test_misuse_exits_2_with_a_message(argv, no_driver, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.strip() and "Traceback" not in err


def test_console_script_usage_error_is_exit_2():
    r = subprocess.run([sys.executable, "-m", "rigd", "run", "--no-such-flag"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "usage:" in r.stderr and "Traceback" not in r.stderr
    assert r.stdout == ""

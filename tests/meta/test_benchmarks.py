"""The benchmark runner (`python -m benchmarks`) as a user runs it, real processes from the
checkout's root: every case named in benchmarks.CASES is listed and answers --help with its
options, a name that is not a case is refused on one line (exit 2, nothing imported for it),
and one case runs end to end on the virtual clock (the soak, a few seconds of rig time) and
prints its figures. The heavy cases are not run: their figures are wall-clock measurements."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def bench(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def cases() -> dict[str, str]:
    from benchmarks import CASES

    return CASES


def test_list_names_every_case_with_what_it_measures():
    p = bench("--list")
    assert p.returncode == 0, p.stderr
    listed = {ln.split()[0]: ln.split(None, 1)[1] for ln in p.stdout.splitlines()}
    assert set(listed) == set(cases()) and len(listed) >= 14
    assert all(len(desc) > 20 for desc in listed.values()), listed


def test_every_case_answers_help_with_its_own_options():
    """Each case imports and parses --help (one interpreter for all: the runner's dispatch
    is the next test's); the options the docs name are there."""
    code = ("import contextlib, io, json, sys\n"
            "from benchmarks import CASES\nfrom benchmarks.__main__ import main\nout = {}\n"
            "for name in CASES:\n    buf = io.StringIO()\n"
            "    with contextlib.redirect_stdout(buf):\n        try:\n"
            "            main([name, '--help'])\n        except SystemExit as e:\n"
            "            out[name] = (e.code, buf.getvalue())\n"
            "print(json.dumps(out))\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    import json

    got = json.loads(p.stdout)
    assert set(got) == set(cases())
    for name, (rc, text) in got.items():
        assert rc == 0 and text.startswith(f"usage: python -m benchmarks {name}"), (name, text)
    for name, opt in (("tick", "--same"), ("tick", "--base"), ("laws", "--base"),
                      ("base", "--instructions"), ("realtime", "--short"), ("study", "--base"),
                      ("study", "--baseline"), ("sinks", "--quick"), ("split", "--quick"),
                      ("api", "--churn-only"), ("drivers", "--only"), ("soak", "--hours")):
        assert opt in got[name][1], (name, opt)


def test_the_runner_dispatches_a_case_and_refuses_a_bad_option():
    p = bench("tick", "--help")
    assert p.returncode == 0 and "--instructions" in p.stdout, p.stderr
    p = bench("config", "--no-such-option")
    assert p.returncode == 2 and "unrecognized arguments" in p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize("name", ["nope", "benchmarks.trees", "trees", "../tools/compile",
                                  "cases.tick", "", "x\n\x1b[31m", "-x"])
def test_a_name_that_is_not_a_case_is_refused_on_one_line(name):
    p = bench(name)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr and p.stdout == ""
    assert "realtime" in p.stderr  # the known cases, listed


def test_no_case_prints_the_usage_and_exits_2():
    p = bench()
    assert p.returncode == 2 and "python -m benchmarks --list" in p.stderr
    assert bench("--help").returncode == 0


def test_list_into_a_closed_pipe_ends_quietly():
    p = subprocess.run(f"'{sys.executable}' -m benchmarks --list | head -1", shell=True,
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and len(p.stdout.splitlines()) == 1 and p.stderr == ""


def test_the_soak_case_runs_end_to_end_and_loses_nothing():
    """A few seconds of rig time through the whole daemon path: the table reads its own log
    back (rigd's reader and the mcap library's summary) and counts every tick."""
    p = bench("soak", "--hours", "0.005", "--baseline-hours", "0.002", timeout=180)
    assert p.returncode == 0, p.stderr[-2000:]
    rows = {ln.split("|")[1].strip(): ln.split("|")[2].strip()
            for ln in p.stdout.splitlines() if ln.startswith("| ")}
    assert rows["ticks expected / run / lost"] == "1,801 / 1,801 / 0", rows
    assert rows["samples in the MCAP log (read back)"].startswith("1,801 (100.0000 %)")
    assert rows["samples in the MCAP log (read back)"].endswith("seq contiguous: True")
    assert rows["/rig/sample, /rig/event messages (mcap summary)"].startswith("1,801, ")


def test_ctrl_c_on_a_long_case_ends_on_one_line():
    import signal
    import time

    p = subprocess.Popen([sys.executable, "-m", "benchmarks", "soak", "--hours", "1"], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(3)  # the case imported and its run under way
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=120)
    finally:
        p.kill()
    assert p.returncode == 130 and err == "benchmarks: interrupted\n", err[-2000:]

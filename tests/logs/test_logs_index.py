"""[run] metadata and `rigd runs`: real daemon runs (virtual clock, short) with [run] and
--note, then `rigd runs DIR` as a real process: each run listed once with its metadata, law,
duration, ending and metrics (replay's), as a table and as --json; filters and sort; a split
run listed once; a corrupt file listed with its error; a FIFO, a socket, a symlink pointing
outside and a directory that is no log skipped without blocking; hostile metadata refused at
load naming run.<field>, or escaped where shown; the API's status shows the metadata and a
SIGHUP does not change it."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from rigd import logs as rlogs

from support.api_daemon import Daemon

ROOT = Path(__file__).resolve().parents[2]

META = """
[run]
operator = "Ana Lab"
rig = "33-230 #2"
purpose = "step <b>response</b> | baseline"
tags = ["step", "baseline"]
"""
STOP_AT_12 = """
[[commands]]
at_s = 12.0
method = "stop"
"""


def rigd(*args, timeout=120, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "rigd", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd)


def ok(*args):
    p = rigd(*args)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    return p


@pytest.fixture(scope="module")
def logdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    cfg = d.parent / "meta.toml"
    cfg.write_text(META)
    stop = d.parent / "stop.toml"
    stop.write_text('[run]\ntags = ["short"]\n' + STOP_AT_12)
    ok("--config", str(cfg), "--duration", "50", "--note", "first run", "--log",
       str(d / "a.mcap"))
    ok("--set", "controller.kind=pi", "--set", 'run.tags=["pi"]', "--duration", "45",
       "--note", "PI, valve 3 half open", "--log", str(d / "b.mcap"))
    ok("--set", "log.split_s=10", "--duration", "35", "--log", str(d / "c.mcap"))
    ok("--config", str(stop), "--duration", "40", "--log", str(d / "d.mcap"))
    (d / "bad.mcap").write_bytes((d / "a.mcap").read_bytes()[:3000])  # cut in its header
    (d / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\xff" * 500)
    os.mkfifo(d / "fifo.mcap")
    os.symlink("/etc/passwd", d / "outside.mcap")
    (d / "notes").mkdir()
    (d / "zero.mcap").touch()
    (d / "e\x1b[2Jvil\n.mcap").touch()  # a hostile name: shown escaped
    os.symlink("nowhere", d / "dangling.mcap")
    os.symlink("a.mcap", d / "alias.mcap")  # inside: the run it names is listed once
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(d / "s.mcap"))
    yield d
    sock.close()


def runs(d, *args):
    p = rigd("runs", str(d), *args, timeout=120)  # a FIFO that blocked would time out here
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    return p


def listed(d, *args):
    return json.loads(runs(d, "--json", *args).stdout)


def test_the_runs_of_a_directory_with_their_metadata(logdir):
    p = runs(logdir)
    rows = [r for r in p.stdout.splitlines() if r.startswith("| ")][1:]
    names = [r.split(" | ")[0][2:] for r in rows]
    assert names == ["a", "b", "c", "d"], p.stdout  # by start time; the split run once
    a, b = rows[0], rows[1]
    assert "| ablsmc | 50.0 | completed | 5001 |" in a
    assert "Ana Lab | 33-230 #2 | step <b>response</b> \\| baseline | step,baseline | first run |" \
        in a, a
    assert "| pi | 45.0 | completed | 4501 |" in b and "PI, valve 3 half open" in b
    assert "| stopped |" in rows[3]
    bad = [x for x in p.stdout.splitlines() if x.startswith("unreadable: ")]
    assert [x.split(": ")[1] for x in bad] == ["bad", "e\\x1b[2Jvil\\n", "junk", "zero"], bad
    assert "\x1b" not in p.stdout and len(p.stdout.splitlines()) == 2 + 4 + 4
    assert "(the file is empty)" in bad[3]
    assert "skipped 6 entries" in p.stderr and "FIFO (1)" in p.stderr and "socket (1)" in \
        p.stderr and "symlink pointing outside the directory (1)" in p.stderr and \
        "directory that is no split run (1)" in p.stderr and "symlink to a run already " \
        "listed (1)" in p.stderr and "dangling or looping symlink" in p.stderr, p.stderr


def test_json_has_replays_figures_and_every_field(logdir):
    got = {e["name"]: e for e in listed(logdir)}
    assert set(got) == {"a", "b", "c", "d", "bad", "junk", "zero", "e\\x1b[2Jvil\\n"}
    a = got["a"]
    assert a["run"] == {"operator": "Ana Lab", "rig": "33-230 #2",
                        "purpose": "step <b>response</b> | baseline",
                        "tags": ["step", "baseline"], "note": "first run"}
    assert a["laws"] == ["ablsmc"] and a["ending"] == "completed" and a["exit_code"] == 0
    run = rlogs.load(logdir / "a.mcap")
    s = run.summary()
    assert a["duration_s"] == s["rig_time_s"] == 50.0 and a["ticks"] == s["ticks"] == 5001
    assert a["tanks"] == [{"tank": t["tank"], "ss_erms": t["ss_erms"], "u_norm2": t["u_norm2"]}
                          for t in s["tanks"]]
    assert a["start_utc"] == run.created_utc and a["losses"] is False and a["error"] is None
    assert run.metadata == a["run"] and s["run"] == a["run"]
    c = got["c"]
    assert c["path"].endswith("/c") and c["duration_s"] == 35.0 and c["ticks"] == 3501
    assert c["run"]["note"] == "" and c["run"]["tags"] == []
    d = got["d"]
    assert d["ending"] == "stopped" and d["duration_s"] < 13.0 and d["run"]["tags"] == ["short"]
    assert "not a readable rigd log" in got["bad"]["error"] and got["bad"]["ticks"] == 0


def test_filters_and_sort(logdir):
    def names(*args):
        return [e["name"] for e in listed(logdir, *args) if e["error"] is None]

    law = listed(logdir, "--law", "pi")
    assert [e["name"] for e in law][:3] == ["b", "bad", "e\\x1b[2Jvil\\n"]  # errors kept
    assert names("--tag", "step") == ["a"]
    assert names("--ending", "stopped") == ["d"]
    assert names("--sort", "duration", "--reverse") == ["a", "b", "c", "d"]
    assert names("--since", "2999-01-01", "--ending", "fault") == []
    p = rigd("runs", str(logdir), "--since", "tomorrow")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "--since tomorrow" in p.stderr
    p = rigd("runs", str(logdir / "a.mcap"))
    assert p.returncode == 2 and "not a directory" in p.stderr and not p.stdout


def test_empty_directory_and_the_default_one(tmp_path, logdir):
    p = runs(tmp_path)
    assert p.stdout == "" and "no runs in" in p.stderr
    env = {**os.environ, "RIGD_LOG_DIR": str(logdir)}
    p = subprocess.run([sys.executable, "-m", "rigd", "runs", "--json", "--tag", "pi"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    assert p.returncode == 0 and json.loads(p.stdout)[0]["name"] == "b", p.stderr


HOSTILE = r"""
[run]
operator = "%s"
rig = 3
purpose = "bidi \u202e txt"
tags = ["a,b", "ok"]
note = "two\nlines"
""" % ("y" * 10_000)


@pytest.mark.parametrize("args, fields", [
    (("--config", "hostile.toml"), ["run.operator", "run.rig", "run.purpose", "run.tags[0]",
                                    "run.note"]),
    (("--note", "a\x1b[31mred" + "x" * 10_000), ["run.note"]),
    (("--set", "run.tags=[" + ",".join(['"t"'] * 33) + "]"), ["run.tags"]),
])
def test_hostile_metadata_is_refused_naming_the_field(tmp_path, args, fields):
    (tmp_path / "hostile.toml").write_text(HOSTILE)
    p = rigd("--duration", "5", "--no-log", *args, timeout=60, cwd=tmp_path)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    lines = p.stderr.splitlines()[1:]
    assert [ln.split(": ")[1] for ln in lines] == fields, p.stderr
    assert all(len(ln) < 300 for ln in lines) and "\x1b" not in p.stderr
    assert "\u202e" not in p.stderr


def test_metadata_shown_escaped_and_an_older_log_without_it(logdir):
    from rigd.logs.index import Entry, table

    hostile = Entry("n\x1bx", "p", run={"note": "\x1b[2J|<script>", "tags": ["a\nb"]},
                    laws=["pi"], duration_s=1.0, ending="completed", ticks=1)
    out = table([hostile])
    assert "\x1b" not in out and "\\x1b[2J\\|<script>" in out and out.count("\n") == 2
    run = rlogs.load(logdir / "b.mcap")
    old = {k: v for k, v in run.config.items() if k != "run"}
    before = rlogs.Run(replace(run.log, meta={**run.log.meta, "config": old}))
    assert before.metadata == {} and before.summary()["run"] == {}
    rep = ok("replay", str(logdir / "b.mcap")).stdout.splitlines()
    assert rep[1] == "run: tags pi; note PI, valve 3 half open", rep[:3]


def test_status_shows_the_metadata_and_a_reload_keeps_it(tmp_path):
    cfg = tmp_path / "lab.toml"
    cfg.write_text(META + '[loop]\nspeed = 1.0\nprogress_s = 0.0\n')
    with Daemon(tmp_path, "run.note=live <i>note</i>", clock="virtual", duration=600.0,
                config=str(cfg)) as d:
        d.wait_ready()
        with d.client() as c:
            st = c.call("status")
        want = {"operator": "Ana Lab", "rig": "33-230 #2",
                "purpose": "step <b>response</b> | baseline", "tags": ["step", "baseline"],
                "note": "live <i>note</i>"}
        assert st["run"] == want
        text = d.ctl("status").stdout.splitlines()
        assert text[1] == ("run: operator Ana Lab, rig 33-230 #2, purpose step <b>response</b> "
                           "| baseline, tags step,baseline; note live <i>note</i>"), text
        cfg.write_text(cfg.read_text().replace("Ana Lab", "Bob"))
        os.kill(d.proc.pid, signal.SIGHUP)
        end = time.monotonic() + 60
        while time.monotonic() < end:
            ev = [e for e in rlogs.load(d.log).events if e.code == "reload_refused"]
            if ev:
                break
            time.sleep(0.3)
        assert ev and "run.operator" in ev[0].message, ev
        with d.client() as c:
            assert c.call("status")["run"]["operator"] == "Ana Lab"
        assert d.stop() == 0, d.err[-2000:]
    run = rlogs.load(d.log)
    assert run.metadata["operator"] == "Ana Lab" and run.summary()["run"] == want


def test_the_command_lines_choices_are_the_indexs():
    """rigd runs' --sort and --ending (spelled in rigd.cli.logs, which must not import the
    index for --help to stay instant) are the index's own keys."""
    from rigd.cli import parser
    from rigd.logs.index import ENDINGS, SORT

    sub = next(a for a in parser()._actions if a.dest == "command").choices["runs"]
    opts = {a.dest: a.choices for a in sub._actions}
    assert list(opts["sort"]) == list(SORT) and set(opts["ending"]) == set(ENDINGS)

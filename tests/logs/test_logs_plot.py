"""Report plots (rigd.logs.plot): the figure of a real run with commands, marks, a law switch
and a trip holds a labelled line for each at its time, the metrics window shaded, a title
with the run's name, laws and date, a unit on every axis; strings from outside are drawn
literally; `rigd replay --plot` writes PNG, SVG and PDF by the suffix and refuses any other
(and a place it cannot write) before reading a log."""

import os
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from rigd import logs as rlogs
from rigd.logs.plot import LABEL_CHARS, MAX_MARKERS, PlotError, check_out, figure, plot, title_of

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[2]
SIM = str(ROOT / "config/sim.toml")
HOSTILE = "$\\frac{x} \u001b[31m red"  # unbalanced mathtext and an escape sequence
SCHEDULE = r"""
[safety]
policy = "hold"
[[commands]]
at_s = 10.0
method = "mark"
params = { note = "pumps primed" }
[[commands]]
at_s = 15.0
method = "mark"
params = { note = "$\\frac{x} \u001b[31m red" }
[[commands]]
at_s = 30.0
method = "set_reference"
params = { tank = 1, signal = 12.0 }
[[commands]]
at_s = 45.0
method = "switch_controller"
params = { kind = "pi" }
[[driver.faults]]
target = "sensor1"
kind = "off"
at_s = 50.0
for_s = 1.0
"""


def rigd(*args, cwd=None):
    p = subprocess.run([sys.executable, "-m", "rigd", *args], capture_output=True, text=True,
                       check=False, timeout=120, cwd=cwd)
    assert "Traceback" not in p.stderr, p.stderr
    return p


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    d = tmp_path_factory.mktemp("plot")
    (d / "schedule.toml").write_text(SCHEDULE)
    p = rigd("--config", SIM, "--config", str(d / "schedule.toml"), "--duration", "60",
             "--log", str(d / "lab-day.mcap"))
    assert p.returncode == 0, p.stderr
    return d


@pytest.fixture(scope="module")
def run(logged):
    return rlogs.load(logged / "lab-day.mcap")


def _texts(fig):
    """(x, text, gid) of every marker label, per axes of the top row."""
    return [[(t.get_position()[0], t.get_text(), t.get_gid()) for t in a.texts if t.get_gid()]
            for a in fig.axes[:2]]


def _lines(a, kind):
    return sorted(ln.get_xdata()[0] for ln in a.lines if ln.get_gid() == kind)


def test_a_labelled_line_per_command_mark_mode_change_and_trip(run):
    fig = figure([run])
    cmds = [c for c in run.commands if c.method != "mark"]
    assert [c.t for c in cmds] == [30.0, 45.0] and [m.t for m in run.marks] == [10.0, 15.0]
    trips = [e for e in run.events if e.severity == "error"]
    assert [e.code for e in trips] == ["state_tripped", "safety_nan"]
    trips = trips[1:]  # the state change is not drawn apart from its cause
    assert [e.code for e in trips] == ["safety_nan"] and 50.0 < trips[0].t < 51.0
    for a in fig.axes:  # every panel: the lines at the right times
        assert _lines(a, "cmd") == [30.0, 45.0]
        assert _lines(a, "mark") == [10.0, 15.0]
        assert _lines(a, "phase") == [40.0, 45.0]  # the loop closing, the switch to pi
        assert _lines(a, "trip") == [trips[0].t]
    want = {10.0: ["mark: pumps primed"], 15.0: ["mark: " + HOSTILE],
            30.0: ["set_reference 1 12"], 40.0: ["closed loop, law ablsmc"],
            45.0: ["switch_controller pi", "closed loop, law pi"], trips[0].t: ["safety_nan"]}
    for column in _texts(fig):  # the labels, once per tank column, above the top row
        assert sorted(x for x, _, _ in column) == sorted(want)
        for x, text, gid in column:
            lines = text.split("\n")
            assert all(len(ln) <= LABEL_CHARS for ln in lines)
            assert [w[:LABEL_CHARS] for w in want[x]] == [ln[:LABEL_CHARS] for ln in lines] \
                or x == 15.0
        assert {x: g for x, _, g in column}[45.0] == "cmd+phase"
    hostile = next(t for x, t, _ in _texts(fig)[0] if x == 15.0)
    assert hostile.startswith("mark: $\\frac{x} \\x1b") and "\x1b" not in hostile
    fig.canvas.draw()  # drawn literally: mathtext would refuse the unbalanced brace


def test_the_window_is_shaded_and_every_axis_has_its_unit(run):
    fig = figure([run])  # the run's [metrics] window, 40-900 s, cut to the run's 0-60 s
    for a in fig.axes:
        [span] = [p for p in a.patches if p.get_gid() == "window"]
        assert (span.get_x(), span.get_x() + span.get_width()) == (40.0, 60.0)
        assert re.search(r"\[(cm|V)\]$", a.get_ylabel()), a.get_ylabel()
        bottom = fig.axes[4 + fig.axes.index(a) % 2]
        assert a.get_shared_x_axes().joined(a, bottom)
    assert [a.get_xlabel() for a in fig.axes[4:]] == ["rig time [s]"] * 2
    assert [a.get_ylabel() for a in fig.axes[::2]] == [
        "tank 1 level y1, reference yr1 [cm]", "pump 1 voltage u1 [V]",
        "disturbance estimate dhat1 [cm]"]
    fig = figure([run], window=(20.0, 30.0))
    [span] = [p for p in fig.axes[3].patches if p.get_gid() == "window"]
    assert (span.get_x(), span.get_width()) == (20.0, 10.0)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[-1] == "metrics window 20-30 s"


def test_the_title_names_the_run_its_laws_and_date(run):
    title = figure([run]).get_suptitle()
    assert run.created_utc[:10] in title and re.search(r" \d\d:\d\d UTC", title)
    assert title.startswith("lab-day · ablsmc, pi · ")


def test_runs_overlaid_on_the_aligned_axis(run):
    fig = figure([run, run], offsets=[0.0, 10.0], window=(0.0, 20.0), align="mark:primed",
                 heading="two")
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[:2] == [title_of(run)] * 2
    assert len(legend) == 4  # a run each, the reference, the window
    y = [ln for ln in fig.axes[0].lines if not ln.get_gid()]
    assert [ln.get_xdata()[0] for ln in y] == [0.0, 0.0, -10.0, -10.0]  # y1 and yr1 of each
    assert fig.axes[4].get_xlabel() == "time from mark:primed [s]"
    assert fig.get_suptitle().startswith("two\n")
    assert _lines(fig.axes[0], "mark") == [0.0, 5.0, 10.0, 15.0]


def test_more_markers_than_drawn_are_counted(run):
    """A burst of marks (a client may send 10,000 in a tick): MAX_MARKERS drawn, the rest
    counted in the title."""
    burst = [(20.0 + i / 1000, "info", "cmd_mark", f'by x: {{"note":"m{i}"}}')
             for i in range(MAX_MARKERS + 50)]
    many = rlogs.Run(replace(run.log, events=burst))
    fig = figure([many])
    assert len(_lines(fig.axes[0], "mark")) == MAX_MARKERS
    assert "(50 more commands and events not drawn)" in fig.get_suptitle()


@pytest.mark.parametrize("suffix, magic", [(".svg", b"<?xml"), (".PDF", b"%PDF-"),
                                           (".png", b"\x89PNG\r\n")])
def test_each_format_by_its_suffix(logged, run, suffix, magic):
    """By `rigd replay --plot` (SVG), and by plot() as replay and compare call it."""
    out = logged / f"fig{suffix}"
    if suffix == ".svg":
        p = rigd("replay", str(logged / "lab-day.mcap"), "--window", "40", "60", "--plot",
                 str(out))
        assert p.returncode == 0, p.stderr
    else:
        plot([run], str(out), window=(40.0, 60.0))
    data = out.read_bytes()
    assert data.startswith(magic) and len(data) > 10_000
    if suffix == ".svg":
        assert b"<svg" in data[:1000] and b"lab-day" in data
    assert not [f for f in os.listdir(logged) if f.startswith(".fig")]  # no temporary left


def test_a_format_or_place_refused_before_any_work(tmp_path):
    fifo = tmp_path / "fig.svg"
    os.mkfifo(fifo)
    (tmp_path / "d.png").mkdir()
    os.symlink(tmp_path / "gone", tmp_path / "dangling.pdf")
    for out, says in [("fig.gif", "suffix: .png, .svg, .pdf"), ("fig", "suffix"),
                      (str(fifo), "not a regular file"), ("d.png", "not a regular file"),
                      ("dangling.pdf", "not a regular file"), ("no/fig.png", "no directory")]:
        p = rigd("replay", "nowhere.mcap", "--plot", out, cwd=tmp_path)
        assert p.returncode == 2 and says in p.stderr and p.stderr.count("\n") == 1, p.stderr
    assert sorted(os.listdir(tmp_path)) == ["d.png", "dangling.pdf", "fig.svg"]
    with pytest.raises(PlotError, match="suffix"):
        check_out("x.jpeg")
    with pytest.raises(PlotError, match="NUL"):
        check_out("x\0.png")
    assert check_out(str(tmp_path / "ok.Svg")) == "svg"

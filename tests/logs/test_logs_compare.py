"""`rigd compare`: an ABLSMC and a PI run aligned on the valve's opening give exactly the
metrics `rigd replay --window` prints for each run over its own window; runs that differ in
duration, loop rate, metric sampling and reference are compared with a warning for each; bad
input (one run, a moment a run lacks, an empty or impossible window, a plot format or place
refused) is one line and exit 2, before any work where it can be. All real processes."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SIM = str(ROOT / "config/sim.toml")
SCHEDULE = """
[[commands]]
at_s = 20.0
method = "mark"
params = { note = "pumps primed" }
"""


def rigd(*args, cwd=None):
    p = subprocess.run([sys.executable, "-m", "rigd", *args], capture_output=True, text=True,
                       check=False, timeout=120, cwd=cwd)
    assert "Traceback" not in p.stderr, p.stderr
    return p


def ok(*args):
    p = rigd(*args)
    assert p.returncode == 0, p.stderr
    return p


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """ablsmc and pi, 260 s each on the virtual clock (the valve opens at 179 s); and a run
    that differs: 250 s, 50 Hz, ‖u‖2 sampled every 0.2 s, tank 2's reference 6 cm."""
    d = tmp_path_factory.mktemp("compare")
    (d / "schedule.toml").write_text(SCHEDULE)
    ok("--config", SIM, "--config", str(d / "schedule.toml"), "--duration", "260",
       "--log", str(d / "ablsmc.mcap"))
    ok("--config", SIM, "--set", "controller.kind=pi", "--duration", "260",
       "--log", str(d / "pi.mcap"))
    ok("--config", SIM, "--duration", "250", "--set", "loop.rate_hz=50", "--set",
       "metrics.sample_s=0.2", "--set", 'reference.tank2={kind="constant",value=6.0}',
       "--log", str(d / "other.mcap"))
    return d


def test_aligned_on_the_valve_the_metrics_are_replays_over_each_window(runs):
    a, p = str(runs / "ablsmc.mcap"), str(runs / "pi.mcap")
    out = ok("compare", a, p, "--align", "valve", "--json")
    c = json.loads(out.stdout)
    assert c["warnings"] == [] and out.stderr == ""
    assert c["align"] == "valve" and c["window_s"] == [0.0, 81.0]  # the valve to the end
    assert [r["controller"] for r in c["runs"]] == ["ablsmc", "pi"]
    assert [r["laws"] for r in c["runs"]] == [["ablsmc"], ["pi"]]  # the loop closed at 40 s
    for r, log in zip(c["runs"], (a, p)):
        assert r["offset_s"] == 179.0 and r["window_s"] == [179.0, 260.0]
        w0, w1 = map(repr, r["window_s"])
        replay = json.loads(ok("replay", log, "--window", w0, w1, "--json").stdout)
        assert r["tanks"] == replay["tanks"]  # every metric, bit for bit
        assert r["tanks"][0]["samples"] == 811  # 179.0, 179.1, ..., 260.0
    base, pi = c["runs"][0]["tanks"], c["runs"][1]["tanks"]
    assert base != pi  # two laws: the comparison has something to say
    for tb, tp, d in zip(base, pi, c["runs"][1]["differences"]):
        for key in ("ss_erms", "u_norm2", "u_max", "u_tv", "u_energy"):
            assert d[key]["abs"] == tp[key] - tb[key]
            assert d[key]["pct"] == pytest.approx(100 * (tp[key] - tb[key]) / abs(tb[key]))
    text = ok("compare", a, p, "--align", "valve").stdout
    assert "aligned on valve" in text and "| ablsmc | ablsmc |" in text and "| pi | pi |" in text
    assert text.count("179-260 s") == 2 and "| ss_eRMS [cm] |" in text
    assert "| tank 2 | ablsmc | pi | Δ | Δ % |" in text


def test_on_rig_time_the_common_span(runs):
    c = json.loads(ok("compare", str(runs / "ablsmc.mcap"), str(runs / "pi.mcap"),
                      "--window", "50", "120", "--json").stdout)
    assert c["align"] is None and c["window_s"] == [50.0, 120.0] and c["warnings"] == []
    assert all(r["window_s"] == [50.0, 120.0] and r["offset_s"] == 0.0 for r in c["runs"])
    c = json.loads(ok("compare", str(runs / "ablsmc.mcap"), str(runs / "pi.mcap"),
                      "--window", "0", "50", "--json").stdout)
    assert [r["laws"] for r in c["runs"]] == [["open loop", "ablsmc"], ["open loop", "pi"]]


def test_every_difference_is_a_warning(runs):
    a, o = str(runs / "ablsmc.mcap"), str(runs / "other.mcap")
    out = ok("compare", a, o, "--align", "valve", "--window", "-10", "100", "--json")
    c = json.loads(out.stdout)
    w = c["warnings"]
    assert c["window_s"] == [-10.0, 71.0]  # cut to what the 250 s run holds after 179 s
    assert any("was cut to -10 to 71 s" in x for x in w), w
    assert any("durations [s] differ: ablsmc 260, other 250" in x for x in w), w
    assert any("loop rates [Hz] differ: ablsmc 100, other 50" in x for x in w), w
    assert any("sample_s" in x and "0.1" in x and "0.2" in x for x in w), w
    assert any("cover different spans" in x and "other -179 to 71 s" in x for x in w), w
    refs = [x for x in w if "references differ" in x]  # tank 1's is the same at 50 Hz
    assert len(refs) == 1 and "yr2 of other" in refs[0] and "by up to 1 cm" in refs[0], w
    assert len(w) == 6
    for x in w:
        assert f"rigd compare: warning: {x}" in out.stderr
    # each run's window in its own rig time, and its metrics that window's
    assert [r["window_s"] for r in c["runs"]] == [[169.0, 250.0]] * 2
    assert [r["norm_sample_s"] for r in c["runs"]] == [0.1, 0.2]


def test_a_moment_a_run_lacks_names_the_run(runs):
    a, p = str(runs / "ablsmc.mcap"), str(runs / "pi.mcap")
    c = json.loads(ok("compare", a, a, "--align", "mark:primed", "--json").stdout)
    assert c["window_s"] == [0.0, 240.0] and c["warnings"] == []  # the same run twice
    assert all(v["abs"] == 0 for k, v in c["runs"][1]["differences"][0].items() if k != "tank")
    r = rigd("compare", a, p, "--align", "mark:primed")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "--align mark:primed" in r.stderr and p in r.stderr


@pytest.mark.parametrize("args, says", [
    (["--window", "5", "5"], "needs finite T0 < T1"),
    (["--window", "nan", "5"], "needs finite T0 < T1"),
    (["--window", "10", "inf"], "needs finite T0 < T1"),
    (["--align", "valve", "--window", "90", "95"], "no common window (aligned on valve)"),
])
def test_bad_windows_and_moments(runs, args, says):
    r = rigd("compare", str(runs / "ablsmc.mcap"), str(runs / "pi.mcap"), *args)
    assert r.returncode == 2 and says in r.stderr and r.stdout == "", r.stderr
    assert r.stderr.count("\n") == 1


def test_bad_input_before_any_work(runs, tmp_path):
    a = str(runs / "ablsmc.mcap")
    one = rigd("compare", a)
    assert one.returncode == 2 and "needs at least two runs, got 1" in one.stderr
    fifo = tmp_path / "fig.png"
    os.mkfifo(fifo)
    (tmp_path / "not.mcap").write_bytes(b"\x89MCAP0\r\n" + os.urandom(64))
    for args, says in [
        (["nowhere.mcap", a, "--plot", str(tmp_path / "x.jpg")], ".png, .svg, .pdf"),
        (["nowhere.mcap", a, "--plot", str(fifo)], "not a regular file"),
        (["nowhere.mcap", a, "--plot", str(tmp_path / "no" / "x.png")], "no directory"),
        (["nowhere.mcap", a, "--window", "3", "1"], "needs finite T0 < T1"),
        (["nowhere.mcap", a], "nowhere.mcap: no such file"),
        ([str(tmp_path / "not.mcap"), a], "not.mcap"),
        ([str(tmp_path), a], str(tmp_path)),
    ]:
        r = rigd("compare", *args, cwd=tmp_path)
        assert r.returncode == 2 and says in r.stderr and r.stdout == "", (args, r.stderr)
    assert not (tmp_path / "x.jpg").exists() and fifo.is_fifo()


def test_the_plot_overlays_the_runs(runs, tmp_path):
    out = tmp_path / "both.pdf"
    ok("compare", str(runs / "ablsmc.mcap"), str(runs / "pi.mcap"), "--align", "valve",
       "--plot", str(out))
    assert out.read_bytes()[:5] == b"%PDF-" and out.stat().st_size > 10_000
    assert [p.name for p in tmp_path.iterdir()] == ["both.pdf"]  # no temporary file left

"""`rigd replay` (CSV, plot, several logs, cut-off and foreign files), `rigd recover` and
`rigd identify` on logs of the simulated rig."""

import csv
import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from rigd.cli import main
from rigd.config import load
from rigd.logs.identify import identify
from rigd.logs.recover import recover
from rigd.run import execute
from rigd.logs.read import LogError
from rigd.logs.parts import read_log

ROOT = Path(__file__).resolve().parents[2]
TABLE3 = ROOT / "config" / "paper-table3.toml"


def logged(tmp_path, name, sets, config=None):
    path = tmp_path / name
    _, res = execute(load(config, [*sets, f"log.path='{path}'"]), progress=False,
                     handle_signals=False)
    return path, res


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    return [logged(d, f"{k}.mcap", [f"controller.kind={k}", "rig.duration_s=12"], TABLE3)
            for k in ("ablsmc", "asmc")]


def test_csv_holds_every_sample(logs, tmp_path, capsys):
    (path, res), _ = logs
    out = tmp_path / "out.csv"
    assert main(["replay", str(path), "--csv", str(out)]) == 0
    rows = list(csv.DictReader(open(out)))
    assert len(rows) == res.ticks
    assert int(rows[-1]["seq"]) == res.ticks - 1 and float(rows[-1]["t"]) == pytest.approx(12.0)
    s = read_log(path).samples
    assert float(rows[500]["u1"]) == s["u1"][500]  # full precision


def test_several_logs_side_by_side_and_plot(logs, tmp_path, capsys):
    out = tmp_path / "fig.png"
    assert main(["replay", *[str(p) for p, _ in logs], "--plot", str(out)]) == 0
    table = capsys.readouterr().out
    assert "| controller |" in table and "ablsmc" in table and "asmc" in table
    assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"
    assert main(["replay", *[str(p) for p, _ in logs], "--json"]) == 0
    both = json.loads(capsys.readouterr().out)
    assert [s["controller"] for s in both] == ["ablsmc", "asmc"]
    assert [s["ticks"] for s in both] == [r.ticks for _, r in logs]


def test_cut_off_log_replays_and_recovers(logs, tmp_path, capsys):
    (path, res), _ = logs
    data = path.read_bytes()
    with open(path, "rb") as f:  # the end record's place: how the writer chunked the run moves it
        end_at = next(m.offset for m in make_reader(f).get_summary().metadata_indexes
                      if m.name == "rigd_log_end")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: end_at * 2 // 3])  # inside the samples, the end record cut away
    log = read_log(cut)
    assert 0 < len(log.samples) < res.ticks
    assert list(log.samples["seq"]) == list(range(len(log.samples)))
    assert log.truncated and log.end is None
    assert main(["replay", str(cut), "--json"]) == 0
    err = capsys.readouterr().err
    assert "ends inside a record" in err and "not closed" in err
    good = tmp_path / "good.mcap"
    r = recover(cut, good)
    assert r["stopped"] and r["messages"] == len(log.samples) + 1 + len(log.events)
    with open(good, "rb") as f:
        n = sum(1 for _, c, _ in make_reader(f).iter_messages() if c.topic == "/rig/sample")
    assert n == len(log.samples)
    assert main(["recover", str(cut), "-o", str(good)]) == 2  # never overwrites


def test_foreign_and_broken_files_give_clear_errors(tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(LogError, match="not an MCAP file"):
        read_log(junk)
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        w.add_message(w.register_channel("/other", "json", sid), 0, b"{}", 0)
        w.finish()
    with pytest.raises(LogError, match="not a rigd log"):
        read_log(foreign)
    assert main(["replay", str(junk)]) == 2
    assert main(["replay", str(tmp_path / "missing.mcap")]) == 2
    assert "missing.mcap: no such file" in capsys.readouterr().err
    assert main(["recover", str(junk), "-o", str(tmp_path / "x.mcap")]) == 2


def test_identify_recovers_the_sim_parameters(tmp_path, capsys):
    """The sim's rig differs from the controllers' model; identify must find the sim's."""
    truth = {"k1": -0.16, "k2": 0.21, "k3": -0.19, "k4": 0.18}
    path, _ = logged(tmp_path, "id.mcap", [
        "rig.duration_s=300", "driver.coupling.mode=off",
        "driver.tanks=[{k_odd=-0.16, k_even=0.21}, {k_odd=-0.19, k_even=0.18}]"])
    r = identify(read_log(path))
    for t, (odd, even) in zip(r["tanks"], (("k1", "k2"), ("k3", "k4"))):
        for got, want in ((t["estimator"]["k"], (truth[odd], truth[even])),
                          (t["least_squares"]["k"], (truth[odd], truth[even]))):
            assert got[0] == pytest.approx(want[0], rel=0.05)
            assert got[1] == pytest.approx(want[1], rel=0.05)
        assert t["estimator"]["converged"] and t["least_squares"]["r2"] > 0.99
    assert main(["identify", str(path)]) == 0
    out = capsys.readouterr().out
    snippet = out[out.index("[model]"):]
    import tomllib

    model = tomllib.loads(snippet)["model"]
    assert model == pytest.approx(truth, rel=0.05)


def test_identify_survives_a_pump_chattering_every_sample():
    """A pump switching 0/12 V every sample (a sign law at saturation) drove Euler (70) to
    overflow: the estimator now restarts with a smaller gain, returns finite figures, and the
    report flags its disagreement with least squares instead of a traceback."""
    import numpy as np

    from rigd.control.estimator import least_squares
    from rigd.control.model import TankModel
    from rigd.logs.identify import P_DEFAULT, estimate

    m, dt = TankModel((-0.1795,), (0.1944,)), 0.01
    x, xs, us = [10.0], [], []
    for k in range(30000):
        u = 12.0 if k % 2 == 0 else 0.0
        xs.append(x[0])
        us.append(u)
        x = m.step(x, [u], dt)
    r = estimate(np.array(xs), np.array(us), dt)
    assert all(np.isfinite(r["k"])) and r["p"] < P_DEFAULT  # the gain was lowered
    k_ls, r2 = least_squares(np.array(xs), np.array(us), dt)
    assert k_ls[1] == pytest.approx(0.1944, rel=1e-3) and r2 > 0.99  # the cross-check holds

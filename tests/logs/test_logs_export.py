"""`rigd export`: a real daemon's run (scheduled mark and set_reference, a live mark over the
API) exported by the CLI as a real process to .mat, Parquet and CSV, each read back by its own
reader (scipy.io.loadmat, pyarrow.parquet, csv) with every sample equal bit for bit and every
event, command and mark equal; a split run by its directory and by its name alike; a
third-party driver's log where that driver is not installed; and the hostile paths."""

import csv
import json
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from rigd import logs as rlogs
from rigd.runtime import record
from rigd.logs import export as ex
from rigd.logs.run import command_of

from support.api_daemon import Daemon
from support.fakes import SCHEDULE, echo_log

ROOT = Path(__file__).resolve().parents[2]

LIVE_NOTE = 'live, "quoted"; é ✓ 🙂'


def rigd(*args, env=None, cwd=None, check=True):
    p = subprocess.run([sys.executable, "-m", "rigd", *map(str, args)], capture_output=True,
                       text=True, timeout=120, env=env, cwd=cwd)
    assert "Traceback" not in p.stderr, p.stderr
    if check:
        assert p.returncode == 0, p.stderr
    return p


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    """60 s of rig time paced at 10x real time, so a live mark lands mid-run."""
    d = tmp_path_factory.mktemp("export")
    (d / "schedule.toml").write_text(SCHEDULE)
    with Daemon(d, "loop.speed=10", duration=60, clock="virtual",
                config=str(d / "schedule.toml")) as dm:
        dm.wait_ready()
        with dm.client() as c:
            c.call("mark", {"note": LIVE_NOTE})
        assert dm.wait(120) == 0, dm.err
    return d


@pytest.fixture(scope="module")
def run(logged):
    r = rlogs.load(logged / "run.mcap")
    assert [(c.method, c.by) for c in r.commands][-2:] == [("mark", "schedule"),
                                                          ("set_reference", "schedule")]
    assert r.marks[0].note == LIVE_NOTE and r.marks[0].by != "schedule" and len(r) == 6001
    assert np.isnan(r["integral1"]).all()  # NaN columns (ablsmc has no integrator) round-trip
    return r


@pytest.fixture(scope="module")
def exported(logged, tmp_path_factory):
    """The run exported once to each format, by the CLI: {format: what it printed}."""
    d = tmp_path_factory.mktemp("out")
    return d, {"mat": rigd("export", logged / "run.mcap", "--to", "mat", "-o", d / "r.mat"),
               "parquet": rigd("export", logged / "run.mcap", "--to", "parquet", "-o", d),
               "csv": rigd("export", logged / "run.mcap", "--to", "csv", "-o", d / "r.csv")}


def same_bits(got, want, field):
    got = np.asarray(got).reshape(-1)
    want = want.view(np.uint8) if want.dtype == np.bool_ else want  # bool: MATLAB's uint8
    assert got.dtype == want.dtype, field
    assert got.tobytes() == np.ascontiguousarray(want).tobytes(), field


def test_mat_round_trip(exported, run):
    import scipy.io

    d, printed = exported
    out = d / "r.mat"
    assert printed["mat"].stdout.strip() == str(out)
    m = scipy.io.loadmat(out, simplify_cells=True)
    assert m["__header__"].startswith(b"MATLAB 5.0 MAT-file, written by rigd")
    seen = []
    for g in ex.GROUPS:
        st = m[g]
        same_bits(st["t"], run.t, "t")
        for n in set(st) - {"t", "units"}:
            same_bits(st[n], run[n], n)
            seen.append(n)
        assert st["units"] == {n: run.units()[n] for n in st if n != "units"}
    assert sorted(seen) == sorted(set(run.fields) - {"t"})  # each field once, t in each group
    assert m["levels"]["units"]["y1"] == "cm" and m["pumps"]["units"]["u2"] == "V"
    ev = m["events"]
    assert list(zip(ev["t"], ev["severity"], ev["code"], ev["message"])) == run.events
    cm = m["commands"]
    assert [(t, me, by, json.loads(p)) for t, me, by, p in
            zip(cm["t"], cm["method"], cm["by"], cm["params"])] == run.commands
    mk = m["marks"]
    assert list(zip(mk["t"], mk["note"], mk["by"])) == run.marks
    meta = m["meta"]
    assert json.loads(meta["config"]) == run.config and meta["toml"] == run.toml
    assert (meta["controller"], meta["name"], meta["rigd_version"]) == ("ablsmc", "run", "0.1.0")
    assert list(meta["fields"]) == list(run.fields) and meta["created_utc"] == run.created_utc


def test_parquet_round_trip(exported, run):
    import pyarrow.parquet as pq

    d, printed = exported
    assert printed["parquet"].stdout.strip() == str(d / "run.parquet")  # -o a directory
    table = pq.read_table(d / "run.parquet")
    assert table.column_names == ["t", *(n for n in run.fields if n != "t")]
    for n in run.fields:
        col = table.column(n).to_numpy()
        assert col.dtype == run[n].dtype, n
        assert col.tobytes() == np.ascontiguousarray(run[n]).tobytes(), n
        assert table.schema.field(n).metadata[b"unit"].decode() == run.units()[n]
    meta = json.loads(table.schema.metadata[b"rigd"])
    assert [rlogs.Event(**e) for e in meta["events"]] == run.events
    assert [rlogs.Command(**c) for c in meta["commands"]] == run.commands
    assert [rlogs.Mark(**k) for k in meta["marks"]] == run.marks
    assert meta["config"] == run.config and meta["units"] == run.units()


def test_csv_round_trip(exported, run):
    tmp_path, printed = exported
    out = tmp_path / "r.csv"
    assert printed["csv"].stdout.split() == [str(out), str(tmp_path / "r-events.csv")]
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == run.fields and len(rows) == 1 + len(run)
    for j, n in enumerate(run.fields):
        want = run[n]
        kind = float if want.dtype.kind == "f" else int
        got = np.array([kind(r[j]) for r in rows[1:]], dtype=want.dtype)
        if want.dtype.kind == "f":  # repr: exact, NaN as nan
            nan = np.isnan(want)
            assert np.array_equal(np.isnan(got), nan), n
            assert got[~nan].tobytes() == want[~nan].tobytes(), n
        else:
            assert got.tobytes() == np.ascontiguousarray(want).tobytes(), n
    with open(tmp_path / "r-events.csv", newline="") as f:
        ev = list(csv.reader(f))
    assert ev[0] == ["t", "severity", "code", "message"]
    assert [rlogs.Event(float(t), s, c, m) for t, s, c, m in ev[1:]] == run.events
    marks = [command_of(rlogs.Event(float(t), s, c, m)) for t, s, c, m in ev[1:] if c == "cmd_mark"]
    assert marks[0].params == {"note": LIVE_NOTE}  # a mark is recognisable by its code


def test_replay_csv_is_the_same_writer(logged, exported, tmp_path):
    rigd("replay", logged / "run.mcap", "--csv", tmp_path / "r.csv")
    assert (exported[0] / "r.csv").read_bytes() == (tmp_path / "r.csv").read_bytes()


def test_default_output_beside_the_log_and_no_overwrite(logged):
    p = rigd("export", logged / "run.mcap", "--to", "csv", cwd=logged)
    assert p.stdout.split() == [str(logged / "run.csv"), str(logged / "run-events.csv")]
    events = (logged / "run-events.csv").read_bytes()
    (logged / "run.csv").unlink()
    (logged / "run-events.csv").write_text("mine")  # one of the two in the way: neither written
    again = rigd("export", logged / "run.mcap", "--to", "csv", check=False)
    assert again.returncode == 2 and "run-events.csv: exists (--force replaces it)" in again.stderr
    assert not (logged / "run.csv").exists() and (logged / "run-events.csv").read_text() == "mine"
    rigd("export", logged / "run.mcap", "--to", "csv", "--force")
    assert (logged / "run-events.csv").read_bytes() == events
    assert not list(logged.glob(".*.part"))


def test_every_field_in_exactly_one_group(run):
    declared = {f.name for f in record.SCALARS + record.PER_TANK + record.MODE} - {"t"}
    assert declared <= {b for names in ex.GROUPS.values() for b in names}  # a new field: decide
    g = ex.groups(run)
    flat = [n for names in g.values() for n in names]
    assert sorted(flat) == sorted(set(run.fields) - {"t"}) and len(flat) == len(set(flat))
    assert g["law"] == ["sigma1", "sigma2", "beta", "kappa", "integral1", "integral2"]
    fake = SimpleNamespace(tanks=1, fields=("t", "y1", "mystery", "held"))
    assert ex.groups(fake) == {"timing": [], "levels": ["y1"], "pumps": [], "observer": [],
                               "law": [], "mode": ["held"], "other": ["mystery"]}


def test_a_split_run_by_its_directory_and_by_its_name(tmp_path):
    rigd("--set", "log.split_s=5", "--duration", "20", "--log", tmp_path / "split.mcap")
    assert len(list((tmp_path / "split").glob("*.mcap"))) >= 3
    for fmt in ("mat", "parquet"):  # the formats that record where the run came from
        a, b = tmp_path / f"a-{fmt}", tmp_path / f"b-{fmt}"
        a.mkdir(), b.mkdir()
        rigd("export", tmp_path / "split", "--to", fmt, "-o", a)
        rigd("export", tmp_path / "split.mcap", "--to", fmt, "-o", b)
        names = sorted(p.name for p in a.iterdir())
        assert names == sorted(p.name for p in b.iterdir()) and names[0].startswith("split")
        for n in names:
            assert (a / n).read_bytes() == (b / n).read_bytes(), n
    import pyarrow.parquet as pq

    assert pq.read_metadata(tmp_path / "a-parquet" / "split.parquet").num_rows == 2001  # joined


def test_a_third_party_drivers_log_without_the_driver(tmp_path):
    import scipy.io

    echo_log(tmp_path)
    rigd("export", tmp_path / "echo.mcap", "--to", "mat", cwd=tmp_path)  # no plugin on the path
    m = scipy.io.loadmat(tmp_path / "echo.mat", simplify_cells=True)
    assert json.loads(m["meta"]["config"])["driver"] == {"kind": "echo_daq", "level_cm": 4.0}
    assert len(m["levels"]["y1"]) == 501 and set(m["levels"]["y1"]) == {4.0}


def test_a_cut_off_log_exports_what_checks_out(logged, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = (logged / "run.mcap").read_bytes()
    cut.write_bytes(data[:len(data) * 2 // 3])
    p = rigd("export", cut, "--to", "csv")
    assert "rigd export: " in p.stderr and "not closed" in p.stderr
    kept = rlogs.load(cut)
    assert 0 < len(kept) < 6001
    with open(tmp_path / "cut.csv") as f:
        assert sum(1 for _ in f) == 1 + len(kept)


def _hostile_fifo(d):
    os.mkfifo(d / "fifo.mcap")
    return [d / "fifo.mcap"], "is a FIFO, not a log file"


def _hostile_dir(d):
    (d / "notes").mkdir()
    (d / "notes" / "x.txt").write_text("hello")
    return [d / "notes"], "a directory without .mcap files"


def _hostile_garbage(d):
    (d / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + os.urandom(4096))
    return [d / "junk.mcap"], "junk.mcap: not a"


@pytest.mark.parametrize("make", [_hostile_fifo, _hostile_dir, _hostile_garbage])
def test_input_that_is_no_log(tmp_path, make):
    args, says = make(tmp_path)
    p = subprocess.run([sys.executable, "-m", "rigd", "export", *map(str, args), "--to", "csv"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and says in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("out, says", [
    ("missing/x.csv", "its directory"),
    ("miss\ning\x1b[2J/x.csv", "miss\\ning\\x1b[2J/x.csv: its directory"),  # one printable line
    ("dangling.csv", "exists (--force replaces it)"),
])
def test_output_paths_refused(logged, tmp_path, out, says):
    os.symlink(tmp_path / "nowhere", tmp_path / "dangling.csv")
    p = rigd("export", logged / "run.mcap", "--to", "csv", "-o", tmp_path / out, check=False)
    assert p.returncode == 2 and says in p.stderr and len(p.stderr.splitlines()) == 1, p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["dangling.csv"]


def test_force_replaces_only_a_file_and_never_the_log(logged, tmp_path):
    log = tmp_path / "x.mcap"
    log.write_bytes((logged / "run.mcap").read_bytes())
    os.mkfifo(tmp_path / "fifo.csv")
    for out, says in ((tmp_path / "fifo.csv", "is not a file"),
                      (log, "is the log being exported")):
        p = rigd("export", log, "--to", "csv", "-o", out, "--force", check=False)
        assert p.returncode == 2 and says in p.stderr, p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["fifo.csv", "x.mcap"]
    assert log.read_bytes() == (logged / "run.mcap").read_bytes()


def _small_files():
    """A child whose files may not exceed 200 kB: a write past that fails (EFBIG)."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))


def test_a_failed_write_leaves_nothing(logged, tmp_path):
    p = subprocess.run([sys.executable, "-m", "rigd", "export", str(logged / "run.mcap"),
                        "--to", "mat", "-o", str(tmp_path)], capture_output=True, text=True,
                       timeout=60, preexec_fn=_small_files)
    assert p.returncode == 3 and "File too large" in p.stderr, p.stderr
    assert f"{tmp_path / 'run'}" in p.stderr and "Traceback" not in p.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_missing_library_names_the_extra(logged, tmp_path):
    code = ("import sys; sys.modules['scipy'] = None; from rigd.cli import main; "
            "sys.exit(main(sys.argv[1:]))")
    p = subprocess.run([sys.executable, "-c", code, "export", str(logged / "run.mcap"), "--to",
                        "mat", "-o", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 1 and "pip install 'rigd[analysis]'" in p.stderr, p.stderr
    assert "scipy" in p.stderr and list(tmp_path.iterdir()) == []


def test_the_cli_formats_are_the_registry():
    from rigd.cli import parser

    sub = next(a for a in parser()._actions if a.dest == "command").choices["export"]
    assert next(a for a in sub._actions if a.dest == "to").choices == tuple(ex.FORMATS)

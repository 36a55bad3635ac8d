"""The compiled tick (tools/compile.py, rigd/accel.py) runs the same arithmetic as the source:
every controller's Table 3 summary, and a pass of identify's estimator (70), is bit-for-bit the
same, and a stale build is never run."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from rigd import accel

from conftest import run_both_ways

ROOT = accel.ROOT

# every law on the Table 3 scenario (30 s: past the 87.33 s step is not needed for equality),
# the default two-tank job with noise, quantisation, pump lag, a sensor fault and a leak, PI
# through its bumpless start and the valve opening, and open loop on a PRBS and a chirp
SCRIPT = r"""
import json, sys
from rigd import accel
from rigd.config import load
from rigd.control import controllers
from rigd.run import execute
runs = [("config/paper-table3.toml", ["rig.duration_s=30", f"controller.kind={k}"])
        for k in controllers.kinds()]
runs.append(("config/sim.toml", ["rig.duration_s=200", "controller.ablsmc.per_tank=true",
             "driver.pump.lag_s=0.05", "driver.tanks=[{noise_std=0.01,quant=0.01},{offset=0.1}]",
             "driver.faults=[{target='sensor1',kind='garbage',at_s=100.0,for_s=0.5},"
             "{target='tank2',kind='leak',at_s=150.0,for_s=20.0}]",
             "safety.policy='hold'"]))
runs.append(("config/sim.toml", ["rig.duration_s=200", "controller.kind=pi",
             "driver.tanks=[{noise_std=0.01},{}]"]))
runs.append(("config/sim-identify.toml", ["rig.duration_s=100", "controller.open_loop.u=["
             "{kind='prbs',low=1.0,high=4.0,bit_s=3.0,seed=5},"
             "{kind='chirp',offset=2.5,amplitude=1.0,f0_hz=0.01,f1_hz=0.5,duration_s=80.0}]"]))
out = []
for path, sets in runs:
    _, res = execute(load(path, sets + ["log.enabled=false"]), progress=False,
                     handle_signals=False)
    out.append([res.ticks, res.exit_code, [t.result() for t in res.tanks],
                [(e.t, e.code) for e in res.events]])
import random
from rigd.control.estimator import euler_pass
rng = random.Random(1)  # the estimator (70) `rigd identify` runs, over levels and voltages
xs, us = [rng.uniform(0.0, 30.0) for _ in range(5000)], [rng.uniform(0.0, 12.0) for _ in range(5000)]
out.append(euler_pass([0.1, 0.1], xs, us, 0.01, -2.0, 0.5))
print(json.dumps({"status": accel.status(), "runs": out}))
"""


def _run(pure: bool) -> dict:
    return run_both_ways(SCRIPT, pure, timeout=300)


def test_compiled_tick_is_bit_identical_to_the_source(compiled_tick):
    fast, pure = _run(pure=False), _run(pure=True)
    assert fast["status"]["source"] == 0 and fast["status"]["compiled"] >= 15
    assert pure["status"] == {"compiled": 0, "source": fast["status"]["compiled"],
                              "pure_forced": True}
    assert fast["runs"] == pure["runs"]  # json floats: repr round-trips, so this is bitwise
    assert any(code.startswith("state_tripped") for run in fast["runs"] for _, code in run[3])


def test_a_stale_extension_gives_way_to_its_source(tmp_path, monkeypatch, capsys):
    src, ext = tmp_path / "m.py", tmp_path / "m.so"
    ext.write_bytes(b"")
    src.write_text("")
    os.utime(ext, (time.time() - 60,) * 2)  # built a minute before the source was edited
    monkeypatch.setattr(accel, "MODULES", ("rigd.m",))
    monkeypatch.setattr(accel, "source", lambda name: src)
    monkeypatch.setattr(accel, "extension", lambda name: ext)
    monkeypatch.setattr(accel, "ROOT", tmp_path)
    monkeypatch.setattr(accel._Finder, "warned", set())
    monkeypatch.delenv("RIGD_PURE", raising=False)
    f = accel._Finder()
    spec = f.find_spec("rigd.m")
    assert spec is not None and spec.origin == str(src)
    assert "older than m.py" in capsys.readouterr().err
    os.utime(ext, None)  # rebuilt: now newer than the source
    os.utime(src, (time.time() - 60,) * 2)
    assert f.find_spec("rigd.m") is None  # the normal finders take the extension
    monkeypatch.setenv("RIGD_PURE", "1")
    assert f.find_spec("rigd.m").origin == str(src)
    assert f.find_spec("rigd.other") is None  # modules off the list are not touched


def test_an_extension_is_stale_when_a_pxd_it_cimports_changed(tmp_path, monkeypatch):
    """A caller compiled against a callee's C methods (its .pxd cimports them) is rebuilt when
    the callee's declarations change: their layout is compiled into it."""
    files = {name: tmp_path / f"{name.split('.')[-1]}.py" for name in ("rigd.a", "rigd.b")}
    for src in files.values():
        src.write_text("")
    files["rigd.a"].with_suffix(".pxd").write_text("from rigd.b cimport B\n\ncdef class A:\n"
                                                   "    cdef B b\n")
    callee = files["rigd.b"].with_suffix(".pxd")
    callee.write_text("cdef class B:\n    cpdef f(self)\n")
    ext = tmp_path / "a.so"
    ext.write_bytes(b"")
    monkeypatch.setattr(accel, "source", lambda name: files[name])
    monkeypatch.setattr(accel, "extension", lambda name: ext)
    old = time.time() - 60
    for p in (files["rigd.a"], files["rigd.a"].with_suffix(".pxd"), files["rigd.b"], callee):
        os.utime(p, (old, old))
    assert accel.declarations("rigd.a") == [files["rigd.a"].with_suffix(".pxd"), callee]
    assert accel.up_to_date("rigd.a")
    os.utime(callee, None)  # the callee's declarations edited after the build
    assert not accel.up_to_date("rigd.a")


def test_an_extension_is_stale_when_a_module_it_cimports_runs_from_source(tmp_path, monkeypatch):
    """A caller built against a callee's compiled type cannot load beside the callee's source
    (the type's size is checked on import): a callee edited after its build, or built never,
    makes the caller stale too, so both run from source."""
    names = ("rigd.a", "rigd.b", "rigd.c")
    files = {n: tmp_path / f"{n.split('.')[-1]}.py" for n in names}
    exts = {n: files[n].with_suffix(".so") for n in names}
    for n in names:
        files[n].write_text("")
        exts[n].write_bytes(b"")
    files["rigd.a"].with_suffix(".pxd").write_text("from rigd.b cimport B\n")
    files["rigd.b"].with_suffix(".pxd").write_text("from rigd.c cimport C\n")
    monkeypatch.setattr(accel, "MODULES", names)
    monkeypatch.setattr(accel, "source", lambda name: files[name])
    monkeypatch.setattr(accel, "extension", lambda name: exts[name] if exts[name].exists() else None)
    old = time.time() - 60
    for p in [*files.values(), *tmp_path.glob("*.pxd")]:
        os.utime(p, (old, old))
    assert accel.cimported("rigd.a") == ["rigd.b", "rigd.c"]
    assert all(accel.up_to_date(n) for n in names)
    os.utime(files["rigd.c"], None)  # c.py edited after its build: a and b, built on it, stale
    assert [accel.up_to_date(n) for n in names] == [False, False, False]
    os.utime(exts["rigd.c"], None)  # c rebuilt
    assert all(accel.up_to_date(n) for n in names)
    exts["rigd.b"].unlink()  # b never built: a, built against it, runs from source too
    assert [accel.up_to_date(n) for n in names] == [False, False, True]


def test_a_build_is_reused_only_for_the_file_it_noted_and_the_sources_as_they_are(
        tmp_path, monkeypatch):
    """prebuilt() (what the package's build copies instead of compiling) names an extension only
    if a build noted these very bytes compiled from the sources as they are now: an edit found
    by content whatever its mtime, a pxd it cimports, $CFLAGS, another file in its place, a
    note of another module or a corrupt note all make it compile again."""
    files = {n: tmp_path / f"{n.split('.')[-1]}.py" for n in ("rigd.a", "rigd.b")}
    for src in files.values():
        src.write_text("x = 1\n")
    files["rigd.a"].with_suffix(".pxd").write_text("from rigd.b cimport B\n")
    callee = files["rigd.b"].with_suffix(".pxd")
    callee.write_text("cdef class B:\n    pass\n")
    ext = tmp_path / "a.so"
    ext.write_bytes(b"compiled a")
    monkeypatch.setattr(accel, "ROOT", tmp_path)
    monkeypatch.setattr(accel, "source", lambda name: files[name])
    monkeypatch.setattr(accel, "extension", lambda name: ext if name == "rigd.a" else None)
    monkeypatch.delenv("CFLAGS", raising=False)
    build = tmp_path / "build"
    assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) is None  # never noted
    accel.record("rigd.a", ext, accel.digest("rigd.a"), build)
    assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) == ext
    assert accel.prebuilt("rigd.b", accel.digest("rigd.b"), build) is None  # none built

    then = files["rigd.a"].stat().st_mtime
    files["rigd.a"].write_text("x = 2\n")  # edited, its mtime set back: the content tells
    os.utime(files["rigd.a"], (then, then))
    assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) is None
    files["rigd.a"].write_text("x = 1\n")
    assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) == ext  # as it was

    callee.write_text("cdef class B:\n    cdef int n\n")  # the layout it compiled against
    assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) is None
    callee.write_text("cdef class B:\n    pass\n")
    monkeypatch.setenv("CFLAGS", "-O0")  # other flags asked for: compiled with them
    assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) is None
    monkeypatch.delenv("CFLAGS")

    ext.write_bytes(b"compiled a, then replaced")  # not the file the build noted
    assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) is None
    accel.record("rigd.b", ext, accel.digest("rigd.a"), build)  # these bytes noted as b
    assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) is None
    for note in (build / "stamps").iterdir():
        note.write_text("{not json")
    accel.record("rigd.a", tmp_path / "b.py", accel.digest("rigd.a"), build)  # another file
    assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) is None


HOSTILE_NOTES = r'''
import os, sys
from pathlib import Path
from rigd import accel
tmp = Path(sys.argv[1])
src, ext, build = tmp / "a.py", tmp / "a.so", tmp / "build"
src.write_text("x = 1\n")
ext.write_bytes(b"compiled a")
accel.ROOT, accel.source = tmp, lambda name: src
accel.extension = lambda name: ext
accel.record("rigd.a", ext, accel.digest("rigd.a"), build)
note = next((build / "stamps").iterdir())
assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) == ext
outside = tmp / "outside.json"
outside.write_text("mine")
for kind in ("fifo", "dev-zero", "huge", "deep", "symlink-out", "fifo-record"):
    note.unlink()
    if kind in ("fifo", "fifo-record"):
        os.mkfifo(note)
    elif kind == "dev-zero":
        note.symlink_to("/dev/zero")
    elif kind == "huge":
        note.write_text(" " * (8 << 20) + "{}")
    elif kind == "deep":
        note.write_text("[" * 100000)
    else:
        note.symlink_to(outside)
    if kind.endswith("record") or kind == "symlink-out":
        accel.record("rigd.a", ext, accel.digest("rigd.a"), build)  # replaces, never through
        assert note.is_file() and not note.is_symlink() and outside.read_text() == "mine", kind
        assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) == ext, kind
    else:
        assert accel.prebuilt("rigd.a", accel.digest("rigd.a"), build) is None, kind
    print(kind, "ok", flush=True)
'''


def test_a_note_that_is_a_fifo_dev_zero_huge_deep_or_a_symlink_is_no_note(tmp_path):
    """The build notes are files anyone with the checkout may have replaced: a FIFO, /dev/zero,
    an 8 MiB or deeply nested file is no note (compiled again, no hang, no traceback), and
    a note written over a FIFO or a symlink replaces it, never writing through (a real
    process, bounded)."""
    p = subprocess.run([sys.executable, "-c", HOSTILE_NOTES, str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stdout + p.stderr
    assert p.stdout.split() == [w for k in ("fifo", "dev-zero", "huge", "deep", "symlink-out",
                                            "fifo-record") for w in (k, "ok")], p.stdout


def test_a_check_reads_each_pxd_once(monkeypatch, compiled_tick):
    """The finder asks up_to_date at every tick module's import, in every process: the loop's
    check walks most of the tick's .pxd files, each read once, and not again while unchanged
    (it read them again per path through the cimports, 210 reads for the 27 modules, ~40 ms
    of each daemon's start-up)."""
    from collections import Counter

    reads: Counter = Counter()
    real = Path.read_text

    def read_text(self, *args, **kwargs):
        if self.suffix == ".pxd":
            reads[self] += 1
        return real(self, *args, **kwargs)

    monkeypatch.setattr(accel, "_PARSED", {})
    monkeypatch.setattr(Path, "read_text", read_text)
    assert accel.up_to_date("rigd.runtime.loop")
    assert len(reads) > 3 and set(reads.values()) == {1}, reads
    assert all(accel.up_to_date(m) for m in accel.MODULES)  # every module: the rest read once
    assert set(reads.values()) == {1}, reads

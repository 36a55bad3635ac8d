"""Hostile files at every path rigd reads (docs/service.md, "Files rigd reads"): a FIFO, a
symlink to /dev/zero, a directory, a dangling symlink, an empty, an oversized or a deeply nested
file, a NUL in the path, wrong types behind a valid checksum. Each case is a real rigd process
with a wall-time bound: a clean error naming the file (exit 2), or the documented behaviour (a
state refused with on_invalid = "fresh" starts fresh; a previous run's hostile log is an
event), never a hang, an unbounded read or a traceback. And a split run killed with SIGKILL
reads back: replay, --as, identify and the last part alone."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rigd.config import load
from rigd.files import shown
from rigd.run import execute
from rigd.service.state import _FIELDS, StateError, _digest
from rigd.service.state import load as load_state
from rigd.logs.parts import read_log

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
SIM = ROOT / "config" / "sim.toml"
BIG = 65 << 20  # sparse: past every bound (1 MiB; a split index's 64 MiB)
REASON = {"fifo": "is a FIFO", "dev_zero": "is a character device",
          "directory": "is a directory", "dangling": "no such file (a dangling symlink)",
          "oversized": "larger than", "deep": "nested too deeply", "empty": ""}


def hostile(path: Path, kind: str, deep: str = "[") -> Path:
    """Put a hostile thing of `kind` at path (deep: the nesting's opening text)."""
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dev_zero":
        path.symlink_to("/dev/zero")
    elif kind == "directory":
        path.mkdir()
    elif kind == "dangling":
        path.symlink_to(path.parent / "gone")
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "oversized":
        with open(path, "wb") as f:
            f.truncate(BIG)
    elif kind == "deep":
        path.write_text(deep + "[" * 100_000)
    return path


def rigd(*args: str, cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    """A real rigd process, bounded in time; never a traceback."""
    r = subprocess.run([sys.executable, "-m", "rigd", *args], cwd=cwd, env=ENV, text=True,
                       capture_output=True, timeout=timeout, stdin=subprocess.DEVNULL)
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    return r


def said(r: subprocess.CompletedProcess, *parts: str) -> bool:
    """One line of stderr holds every part (the file's name and the reason)."""
    return any(all(p in line for p in parts) for line in r.stderr.splitlines())


def events(r: subprocess.CompletedProcess) -> dict[str, str]:
    return {e["code"]: e["message"] for e in json.loads(r.stdout)["events"]}


# ---- the config (rigd check: what run, SIGHUP and emulate read through) -------------------
@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "directory", "dangling", "oversized",
                                  "deep"])
def test_config_file(kind, tmp_path):
    p = hostile(tmp_path / "lab.toml", kind, deep="x = ")
    r = rigd("check", "--config", p.name, cwd=tmp_path)
    assert r.returncode == 2 and said(r, "lab.toml", REASON[kind]), r.stderr


def test_an_empty_config_is_the_defaults(tmp_path):
    hostile(tmp_path / "lab.toml", "empty")
    assert rigd("check", "--config", "lab.toml", cwd=tmp_path).returncode == 0


# ---- the state file ------------------------------------------------------------------------
def resume(d: Path, *sets: str) -> subprocess.CompletedProcess:
    s = [f"state.path='{d / 'state.json'}'", "rig.duration_s=1", *sets]
    return rigd("--resume", "--no-log", "--json", *[a for x in s for a in ("--set", x)],
                cwd=d)


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "directory", "dangling", "empty",
                                  "oversized", "deep"])
def test_state_file_refused(kind, tmp_path):
    hostile(tmp_path / "state.json", kind)
    r = resume(tmp_path)
    reason = REASON[kind] or "corrupt (not valid JSON"
    assert r.returncode == 2 and said(r, f"state file {tmp_path / 'state.json'}", reason), \
        r.stderr


def test_a_fifo_at_the_state_files_temporary_name_is_replaced_not_waited_on(tmp_path):
    """The state is written to state.json.tmp, then renamed: a FIFO left there made the
    stop's write wait forever (the way out overran its bound, exit 1)."""
    os.mkfifo(tmp_path / "state.json.tmp")
    sets = [f"state.path='{tmp_path / 'state.json'}'", "state.every_s=0.5",
            "open_loop.until_s=1", "rig.duration_s=3"]
    r = rigd("--no-log", *[a for x in sets for a in ("--set", x)], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "state.json").read_text())["body"]["rig_time_s"] > 0
    assert not (tmp_path / "state.json.tmp").exists()


def test_a_fifo_state_with_on_invalid_fresh_starts_fresh(tmp_path):
    hostile(tmp_path / "state.json", "fifo")
    r = resume(tmp_path, "state.on_invalid='fresh'")
    assert r.returncode == 0 and "is a FIFO" in events(r)["state_refused"]


@pytest.fixture(scope="module")
def state_doc(tmp_path_factory):
    """A state file as rigd writes it at the stop of a short run."""
    d = tmp_path_factory.mktemp("state")
    cfg = load(None, [f"state.path='{d / 'state.json'}'", "state.every_s=0.5",
                      "open_loop.until_s=1", "rig.duration_s=3", f"log.dir='{d}'"])
    assert execute(cfg, progress=False, handle_signals=False)[1].exit_code == 0
    return json.loads((d / "state.json").read_text())


def resealed(doc: dict, body: dict) -> str:
    return json.dumps({"sha256": _digest(body), "body": body})


@pytest.mark.parametrize("field", sorted(_FIELDS))
@pytest.mark.parametrize("how", ["missing", "wrong type"])
def test_every_state_field_is_typed_behind_the_checksum(state_doc, tmp_path, field, how):
    body = dict(state_doc["body"])
    if how == "missing":
        del body[field]
    else:
        body[field] = 1.0 if field == "run" else "1.0"
    p = tmp_path / "state.json"
    p.write_text(resealed(state_doc, body))
    cfg = load(None, [f"state.path='{p}'", "log.enabled=false"])
    with pytest.raises(StateError, match=f"malformed .*{field} must be"):
        load_state(str(p), cfg)


@pytest.mark.parametrize("on_invalid", ["refuse", "fresh"])
def test_a_string_rig_time_or_a_missing_written_ns_is_refused_not_an_internal_error(
        state_doc, tmp_path, on_invalid):
    body = {**state_doc["body"], "rig_time_s": "12.5"}
    del body["written_ns"]
    (tmp_path / "state.json").write_text(resealed(state_doc, body))
    r = resume(tmp_path, f"state.on_invalid='{on_invalid}'")
    if on_invalid == "refuse":
        assert r.returncode == 2 and said(r, "state file", "rig_time_s must be a finite time")
    else:
        assert r.returncode == 0 and "written_ns must be" in events(r)["state_refused"]


# ---- the API token -------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "dangling", "oversized", "nul"])
def test_token_file(kind, tmp_path):
    path = "tok\\u0000en" if kind == "nul" else str(hostile(tmp_path / "token", kind))
    if kind == "oversized":
        os.chmod(path, 0o600)
    r = rigd("--set", "loop.clock=wall", "--duration", "1", "--no-log", "--set",
             "api.tcp_port=0", "--set", f'api.token_file="{path}"', cwd=tmp_path)
    reason = "holds a NUL" if kind == "nul" else REASON[kind]
    assert r.returncode == 2 and said(r, "api.token_file", reason), r.stderr


# ---- studies -------------------------------------------------------------------------------
def study(d: Path, base: str, *args: str, command: str = "study",
          config: str = "s.toml") -> subprocess.CompletedProcess:
    (d / "s.toml").write_text(f'[study]\nbase = "{base}"\nset = ["rig.duration_s=1"]\n')
    extra = ["--controller", "asmc"] if command == "tune" else []
    return rigd(command, "--config", config, "--out", "out", "--jobs", "1", "--no-progress",
                *extra, *args, cwd=d)


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "nul"])
def test_study_base(kind, tmp_path):
    base = "b\\u0000ase.toml" if kind == "nul" else hostile(tmp_path / "base.toml", kind).name
    r = study(tmp_path, base)
    reason = "holds a NUL" if kind == "nul" else REASON[kind]
    assert r.returncode == 2 and said(r, "base", reason), r.stderr


@pytest.mark.parametrize("command", ["study", "tune"])
@pytest.mark.parametrize("kind", ["fifo", "dev_zero"])
def test_study_and_tune_config(command, kind, tmp_path):
    hostile(tmp_path / "hostile.toml", kind)
    r = study(tmp_path, str(SIM), command=command, config="hostile.toml")
    assert r.returncode == 2 and said(r, "hostile.toml", REASON[kind]), r.stderr


@pytest.mark.parametrize("kind", ["fifo", "deep"])
def test_study_results_manifest(kind, tmp_path):
    (tmp_path / "out").mkdir()
    hostile(tmp_path / "out" / "study.json", kind)
    r = study(tmp_path, str(SIM))
    assert r.returncode == 2 and said(r, "study.json", REASON[kind]), r.stderr


# ---- split logs: the index and the parts -----------------------------------------------------
@pytest.fixture(scope="module")
def split(tmp_path_factory):
    """A split log of three parts, as a virtual-clock run writes it."""
    d = tmp_path_factory.mktemp("split")
    r = rigd("--duration", "3", "--set", "log.split_s=1", "--log", str(d / "run.mcap"), cwd=d)
    assert r.returncode == 0 and len(list((d / "run").glob("*.mcap"))) >= 3
    return d / "run"


def damaged(split: Path, tmp: Path, case: str) -> Path:
    d = tmp / "run"
    shutil.copytree(split, d)
    index = d / "index.json"
    if case == "fifo_part":
        os.mkfifo(d / "run-00009.mcap")
        return d
    index.unlink()
    if case in ("fifo", "deep"):
        hostile(index, case)
    else:
        doc = json.loads((split / "index.json").read_text())
        doc.update({"files": 5} if case == "files" else {})
        if case == "samples":
            doc["files"][1]["samples"] = "lots"
        index.write_text(json.dumps(doc))
    return d


INDEX_CASES = {"files": "files: must be a list", "samples": "files[1].samples: must be a count",
               "deep": "nested too deeply", "fifo": "is a FIFO", "fifo_part": "is a FIFO"}


@pytest.mark.parametrize("case", sorted(INDEX_CASES))
def test_replay_of_a_hostile_split_directory(split, tmp_path, case):
    d = damaged(split, tmp_path, case)
    r = rigd("replay", str(d), cwd=tmp_path)
    assert r.returncode == 2 and said(r, str(d), INDEX_CASES[case]), r.stderr


@pytest.mark.parametrize("cmd", [["identify"], ["replay", "--as", "asmc"]])
def test_identify_and_as_of_a_hostile_index(split, tmp_path, cmd):
    d = damaged(split, tmp_path, "files")
    r = rigd(*cmd, str(d), cwd=tmp_path)
    assert r.returncode == 2 and said(r, "index.json", INDEX_CASES["files"]), r.stderr


# ---- start-up: the previous run's log in log.dir ---------------------------------------------
@pytest.mark.parametrize("case", ["fifo_log", "dev_zero_log", "fifo_index", "files",
                                  "fifo_part"])
def test_startup_reports_a_hostile_previous_log_and_runs(split, tmp_path, case):
    logs = tmp_path / "logs"
    logs.mkdir()
    if case == "fifo_log":
        os.mkfifo(logs / "zz.mcap")  # names sort by start time: this is the newest
        expect = "zz.mcap: is a FIFO"
    elif case == "dev_zero_log":
        hostile(logs / "zz.mcap", "dev_zero")
        expect = "zz.mcap: is a character device"
    else:
        d = damaged(split, tmp_path, "files" if case == "files" else "fifo")
        if case == "fifo_part":  # an unfinished run whose open part is a FIFO
            doc = json.loads((split / "index.json").read_text())
            doc["complete"] = False
            doc["files"][-1]["file"] = "run-00009.mcap"
            (d / "index.json").unlink()
            (d / "index.json").write_text(json.dumps(doc))
            os.mkfifo(d / "run-00009.mcap")
        d.rename(logs / "zz")
        expect = {"fifo_index": "index.json: is a FIFO", "files": "files: must be a list",
                  "fifo_part": "run-00009.mcap: is a FIFO"}[case]
    r = rigd("--duration", "1", "--json", "--set", f"log.dir='{logs}'", cwd=tmp_path)
    assert r.returncode == 0 and expect in events(r)["predecessor_crashed"], r.stdout[-2000:]


# ---- SIGHUP: the config read again -----------------------------------------------------------
def wait_for(check, timeout_s: float = 60.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if check():
            return True
        time.sleep(0.1)
    return False


RELOAD = {"fifo": "lab.toml: is a FIFO", "dev_zero": "lab.toml: is a character device",
          "oversized": "lab.toml: 68157440 bytes, larger than", "deep": "nested too deeply"}


@pytest.mark.parametrize("kind", sorted(RELOAD))
def test_sighup_with_a_hostile_config_changes_nothing_and_the_run_goes_on(kind, tmp_path):
    cfg = tmp_path / "lab.toml"
    cfg.write_text('[loop]\nclock = "wall"\n[rig]\nduration_s = "forever"\n')
    log = tmp_path / "run.mcap"
    p = subprocess.Popen([sys.executable, "-m", "rigd", "--config", str(cfg), "--json",
                          "--log", str(log)], cwd=tmp_path, env=ENV, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert wait_for(lambda: log.exists() and log.stat().st_size > 4096), "no run"
        cfg.unlink()
        hostile(cfg, kind, deep="x = ")
        p.send_signal(signal.SIGHUP)
        assert wait_for(lambda: any(e[2] == "reload_failed" for e in read_log(log).events),
                        30), "the reload was not reported"
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate(timeout=30)
    assert "Traceback" not in err and p.returncode == 0
    failed = {e["code"]: e["message"] for e in json.loads(out)["events"]}["reload_failed"]
    assert RELOAD[kind] in failed and "goes on unchanged" in failed, failed


# ---- a split run killed with SIGKILL ---------------------------------------------------------
def children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


@pytest.fixture(scope="module", params=["daemon", "daemon_and_writer"])
def killed(request, tmp_path_factory):
    """`rigd --set loop.clock=wall --set log.split_s=1.0 --duration 60 --log ks.mcap`, SIGKILLed
    when its third part is begun (and its writer with it, or left to seal the log)."""
    d = tmp_path_factory.mktemp("killed")
    p = subprocess.Popen([sys.executable, "-m", "rigd", "--set", "loop.clock=wall", "--set",
                          "log.split_s=1.0", "--duration", "60", "--log", str(d / "ks.mcap")],
                         cwd=d, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    try:
        assert wait_for(lambda: (d / "ks" / "ks-00002.mcap").exists()), "no third part"
        time.sleep(0.3)
        victims = [p.pid] + (children(p.pid) if request.param == "daemon_and_writer" else [])
        for pid in victims:
            os.kill(pid, signal.SIGKILL)
    finally:
        p.kill()
        err = p.communicate(timeout=30)[1]
    assert "Traceback" not in err
    if request.param == "daemon":  # its writer seals the last part, then exits
        assert wait_for(lambda: json.loads((d / "ks" / "index.json").read_text())["complete"])
    return request.param, d / "ks"


@pytest.mark.parametrize("cmd", [["replay"], ["replay", "--as", "asmc", "--plant", "model"],
                                 ["identify"], ["last part"]])
def test_a_killed_split_run_reads_back(killed, tmp_path, cmd):
    how, d = killed
    if cmd == ["last part"]:
        cmd, target = ["replay"], str(sorted(d.glob("*.mcap"))[-1])
    else:
        target = str(d)
    r = rigd(*cmd, target, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    if cmd[0] == "replay":  # the unfinished end is said, not hidden
        assert said(r, "the daemon ended without closing the log" if how == "daemon" else
                    "the log was not closed (daemon and writer killed?)"), r.stderr


# ---- the walk: every hostile kind at every path, each a refusal within its bound -------------
KINDS = ("fifo", "dev_zero", "dev_zero_link", "directory", "oversized", "deep", "nul_bytes",
         "no_permission", "dangling", "nul_path")
SAID = {"fifo": "is a FIFO", "dev_zero": "is a character device",
        "dev_zero_link": "is a character device", "directory": "is a directory",
        "no_permission": "Permission denied", "dangling": "no such file",
        "nul_path": "NUL"}  # the content kinds: the file named, the reason its own
NUL_KEY = {"state": "state.path", "token": "api.token_file", "study_base": "study.base"}
LOGS = ("replay", "identify", "recover", "split_index", "split_part")  # a directory there:
# a split log's, read as one
REFUSAL_S = 4.0  # a refusal's bound beyond the same command's start-up on a regular file


def placed(d: Path, name: str, kind: str) -> str:
    """The path to give rigd for a hostile `kind` named name in d."""
    p = d / name
    if kind == "dev_zero":
        return "/dev/zero"
    if kind == "nul_path":
        return str(p) + "\x00x"
    if kind in ("dev_zero_link", "deep", "nul_bytes", "no_permission"):
        {"dev_zero_link": lambda: p.symlink_to("/dev/zero"),
         "deep": lambda: p.write_text("x = " + "[" * 100_000),
         "nul_bytes": lambda: p.write_bytes(b"x = 1\x00\x00\n" * 64),
         "no_permission": lambda: (p.write_text("x = 1\n"), p.chmod(0))}[kind]()
    else:
        hostile(p, kind)
    if kind in ("deep", "nul_bytes", "oversized"):  # the owner's alone: as a token must be
        p.chmod(0o600)
    return str(p)


def as_set(path: str) -> str:
    """A path as a TOML string for --set (JSON's escapes, \\u0000 for a NUL, are TOML's)."""
    return json.dumps(path)


def _config(d, p):
    return ["check", "--config", p], p


def _run_config(d, p):
    return ["--config", p, "--duration", "1", "--no-log"], p


def _state(d, p):
    return ["--resume", "--no-log", "--duration", "1", "--set", f"state.path={as_set(p)}"], p


def _token(d, p):
    return ["--set", "loop.clock=wall", "--duration", "1", "--no-log", "--set",
            "api.tcp_port=0", "--set", f"api.token_file={as_set(p)}"], "api.token_file"


def _ctl_token(d, p):  # read before any connection is tried
    return ["ctl", "--tcp", "1", "--token-file", p, "status"], p


def _study_file(d, p):
    return ["study", "--config", p, "--out", str(d / "out"), "--no-progress"], p


def _tune_file(d, p):
    return ["tune", "--config", p, "--controller", "asmc", "--out", str(d / "out"),
            "--no-progress"], p


def _study_base(d, p):
    (d / "s.toml").write_text(f"[study]\nbase = {as_set(p)}\n")
    return ["study", "--config", str(d / "s.toml"), "--out", str(d / "out"),
            "--no-progress"], "study.base"


def _log_file(cmd):
    def args(d, p):
        extra = ["-o", str(d / "good.mcap")] if cmd == "recover" else []
        return [cmd, p, *extra], p
    return args


def _manifest(d, p):
    (d / "s.toml").write_text(f'[study]\nbase = "{SIM}"\nset = ["rig.duration_s=1"]\n')
    return ["study", "--config", str(d / "s.toml"), "--out", str(d / "out"),
            "--no-progress"], p


def _split_dir(d, p):
    return ["replay", str(d / "run")], p


FOUND = {"study_manifest": ("out/study.json", _manifest),  # found on disk, not given
         "split_index": ("run/index.json", _split_dir),
         "split_part": ("run/run-00001.mcap", _split_dir)}
FILE_PATHS = {**FOUND, "config": ("lab.toml", _config), "run_config": ("lab.toml", _run_config),
              "state": ("state.json", _state), "token": ("token", _token),
              "ctl_token": ("token", _ctl_token),
              "study_file": ("s.toml", _study_file), "tune_file": ("t.toml", _tune_file),
              "study_base": ("base.toml", _study_base),
              "replay": ("x.mcap", _log_file("replay")),
              "identify": ("x.mcap", _log_file("identify")),
              "recover": ("x.mcap", _log_file("recover"))}


def refused(args: list[str], cwd: Path, bound_s: float, kind: str
            ) -> subprocess.CompletedProcess:
    """rigd with args, as root without the right to read what it may not (no_permission)."""
    pre = ["setpriv", "--bounding-set=-dac_override,-dac_read_search"] \
        if kind == "no_permission" else []
    try:
        r = subprocess.run([*pre, sys.executable, "-m", "rigd", *args], cwd=cwd, env=ENV,
                           text=True, capture_output=True, timeout=bound_s,
                           stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        pytest.fail(f"rigd {' '.join(args)!r}: no refusal within {bound_s:.1f} s (a hang?)")
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    return r


def timed(*args: str, cwd: Path) -> float:
    t = time.monotonic()
    assert rigd(*args, cwd=cwd).returncode == 0
    return time.monotonic() - t


@pytest.fixture(scope="module")
def startup_s(tmp_path_factory) -> float:
    """What `rigd check` of a regular config takes now (the machine's load in it)."""
    d = tmp_path_factory.mktemp("startup")
    (d / "lab.toml").write_text("")
    return timed("check", "--config", "lab.toml", cwd=d)


@pytest.fixture(scope="module")
def replay_s(split) -> float:
    """What `rigd replay` of the regular split log takes now: a log command's start-up, and
    the parts read before a hostile one."""
    return timed("replay", str(split), cwd=split.parent)


class TestEveryFilePath:
    """Every file path rigd reads, each hostile kind: a class of its own, so tools/test.sh's
    loadscope runs its ~140 processes on another worker than the rest of the module's ~80
    (its module fixtures are built again there: a check, a split run and its replay)."""

    @pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("setpriv"),
                        reason="no_permission drops root's file capabilities with setpriv")
    @pytest.mark.parametrize("kind", KINDS)
    @pytest.mark.parametrize("where", sorted(FILE_PATHS))
    def test_every_file_path_refuses_every_hostile_kind(self, where, kind, tmp_path, startup_s,
                                                        request):
        if kind == "nul_path" and where not in NUL_KEY:
            pytest.skip("a command line cannot hold a NUL; a TOML string can")
        if kind in ("dev_zero", "nul_path") and where in FOUND:
            pytest.skip("a file found on disk has its name; a symlink there stands for /dev/zero")
        name, make = FILE_PATHS[where]
        if where in FOUND:
            (tmp_path / name).parent.mkdir()
            if where.startswith("split"):
                shutil.copytree(request.getfixturevalue("split"), tmp_path / "run",
                                dirs_exist_ok=True)
                (tmp_path / name).unlink()
        args, named = make(tmp_path, placed(tmp_path, name, kind))
        slow = where in LOGS or where in FOUND  # imports the log reader, or runs a study
        base_s = request.getfixturevalue("replay_s") if slow else startup_s
        r = refused(args, tmp_path, REFUSAL_S + 2 * base_s, kind)
        named = NUL_KEY[where] if kind == "nul_path" else shown(named)
        reason = "directory" if kind == "directory" and where in LOGS else SAID.get(kind, "")
        assert r.returncode == 2 and said(r, named, reason), (r.returncode, r.stderr)


# ---- the emulator's firmware ELF ------------------------------------------------------------
@pytest.mark.parametrize("kind", ["fifo", "dev_zero_link", "directory"])
def test_the_firmware_elf_is_a_regular_file_or_a_refusal(kind, tmp_path, startup_s):
    """simavr was handed the path as given: a FIFO there hung `rigd emulate` (10 s, no exit)."""
    from rigd.drivers.emulators import avr

    if avr.missing():
        pytest.skip(avr.missing())
    elf = placed(tmp_path, "fw.elf", kind)
    r = refused(["emulate", "--config", str(ROOT / "config" / "hil-firmware.toml"), "--set",
                 f"driver.port='{tmp_path / 'pty'}'", "--set",
                 f"emulator.firmware.elf='{elf}'", "--duration", "1"], tmp_path,
                REFUSAL_S + 2 * startup_s, kind)
    assert r.returncode == 3 and said(r, elf, SAID[kind]), r.stderr

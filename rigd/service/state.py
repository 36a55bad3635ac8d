"""The state file: what a run has learnt, kept across restarts (`--resume`, [state]).

It holds the law's named adaptive state (Controller.state(): ABLSMC's beta and kappa, ASMC's
beta, PI's integrators), the estimators' xhat and dhat, the identified model in use ([model]
k1..k4), the references and how far along them the run is (ref_time_s), and the config's
identity: every key that cannot change while running (docs/service.md). It is written
atomically (a temp file, fsync, rename, fsync of the directory), so a kill at any moment leaves
the previous file or the new one, never half of one; a SHA-256 over the body catches the rest.

A resumed run restores that state into a fresh law and starts it in closed loop at once (no
open-loop phase, no start(): the restored state is the law's memory); the supervisor still
judges every reading first, so the law runs from the first reading that passes its checks.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .. import files
from ..errors import RigdError

if TYPE_CHECKING:
    from ..config import Config
    from ..control.law import ControlLaw

FORMAT = "rigd-state/1"
# sections (or keys) a running daemon may change (SIGHUP, the control API), and so may a
# restart, and those that do not shape what the law learns ([api], [[commands]]): they are
# not part of the identity a state file must match
LIVE = ("reference", "safety", "log", "rerun", "state", "metrics", "open_loop", "api",
        "commands")
NOT_IDENTITY = {("rig", "duration_s"), ("loop", "progress_s")}
MAX_BYTES = 1 << 20  # a state file is a few kB (the config's identity is most of it)
MAX_DEPTH = 24  # the body and its identity: the config's 16, and the file's own levels


class StateError(RigdError):
    """A state file that cannot be resumed from; the message says which file and why."""


class NoState(StateError):
    """No state file yet (a first start with --resume): a fresh start, not a refusal."""


def identity(cfg: Config) -> dict[str, Any]:
    """The config a state belongs to: everything but the live keys (and of [controller] only
    the kind: gains are live, the adaptive state is what the file carries)."""
    data = cfg.model_dump(mode="json", by_alias=True)
    out = {k: v for k, v in data.items() if k not in LIVE and k != "controller"}
    out["controller"] = {"kind": cfg.controller.kind}
    for section, key in NOT_IDENTITY:
        out.get(section, {}).pop(key, None)
    return out


@dataclass
class Snapshot:
    """Taken on the control thread (a few list copies), written on another."""

    t: float
    ref_time_s: float
    kind: str
    law: dict[str, list[float]]
    xhat: list[float]
    dhat: list[float]
    wall_ns: int

    @classmethod
    def of(cls, law: ControlLaw, t: float, ref_offset_s: float,
           controller=None) -> "Snapshot":
        """`controller`: the law whose state to keep (default: the one running)."""
        c = controller if controller is not None else law.controller
        return cls(t, t + ref_offset_s, c.kind, c.state(), list(law.xhat), list(law.dhat),
                   time.time_ns())


def document(snap: Snapshot, cfg: Config, run: str) -> dict[str, Any]:
    """The file's content: the body and its checksum."""
    ref = cfg.reference.model_dump(mode="json", by_alias=True)
    body = {"format": FORMAT, "run": run, "written_ns": snap.wall_ns, "rig_time_s": snap.t,
            "ref_time_s": snap.ref_time_s, "controller": {"kind": snap.kind, "state": snap.law},
            "xhat": snap.xhat, "dhat": snap.dhat,
            "model": {k: getattr(cfg.model, k) for k in ("k1", "k2", "k3", "k4")},
            "references": ref, "identity": identity(cfg)}
    return {"sha256": _digest(body), "body": body}


def _digest(body: dict) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def write(path: str, doc: dict[str, Any]) -> None:
    """Atomically: the old file or the new one survives any kill, never a mix."""
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    files.write_atomic(path, json.dumps(doc))
    fd = os.open(d, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def load(path: str, cfg: Config) -> dict[str, Any]:
    """The body of a state file this config may resume from; StateError otherwise: not a
    regular file of at most MAX_BYTES (a FIFO, /dev/zero), not JSON, nested deeper than
    MAX_DEPTH, a checksum that does not match, a field of the wrong type (the checksum vouches
    for the bytes, not for who wrote them), or another config's."""

    if not os.path.lexists(path):
        raise NoState(f"state file {path}: no such file (nothing to resume from)")
    try:
        data = files.read_bytes(path, "state file", MAX_BYTES)
    except files.FileError as exc:
        raise StateError(f"state file {exc}") from None
    try:
        doc = files.parse_json(data, path, MAX_DEPTH)
    except files.FileError as exc:
        raise StateError(f"state file {path}: corrupt ({str(exc).removeprefix(path + ': ')})"
                         ) from None
    body = doc.get("body") if isinstance(doc, dict) else None
    if not isinstance(body, dict) or doc.get("sha256") != _digest(body):
        raise StateError(f"state file {path}: corrupt (its checksum does not match)")
    if body.get("format") != FORMAT:
        raise StateError(f"state file {path}: format {_short(body.get('format'))}, expected "
                         f"{FORMAT}")
    wrong = _schema_errors(body)
    if wrong:
        raise StateError(f"state file {path}: malformed ({'; '.join(wrong[:4])}"
                         f"{'; ...' if len(wrong) > 4 else ''})")
    diff = _differences(body["identity"], identity(cfg))
    if diff:
        raise StateError(f"state file {path}: from another config ({'; '.join(diff[:4])}"
                         f"{'; ...' if len(diff) > 4 else ''})")
    return body


def _time(v: Any) -> bool:
    return _number(v) and v >= 0.0


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _numbers(v: Any) -> bool:
    return isinstance(v, list) and all(_number(x) for x in v)


# every field of a body and what it must be (restore() checks the values against the law)
_FIELDS: dict[str, tuple[str, Any]] = {
    "run": ("a string", lambda v: isinstance(v, str)),
    "written_ns": ("an integer >= 0", lambda v: isinstance(v, int) and not isinstance(v, bool)
                   and 0 <= v < 1 << 63),
    "rig_time_s": ("a finite time >= 0", _time),
    "ref_time_s": ("a finite time >= 0", _time),
    "controller": ("{kind: a string, state: {name: [numbers]}}", lambda v: isinstance(
        v, dict) and isinstance(v.get("kind"), str) and isinstance(v.get("state"), dict)
        and all(isinstance(k, str) and _numbers(x) for k, x in v["state"].items())),
    "xhat": ("a list of finite numbers", _numbers),
    "dhat": ("a list of finite numbers", _numbers),
    "model": ("{k1..k4: finite numbers}", lambda v: isinstance(v, dict) and all(
        _number(v.get(k)) for k in ("k1", "k2", "k3", "k4"))),
    "references": ("a table", lambda v: isinstance(v, dict)),
    "identity": ("a table", lambda v: isinstance(v, dict)),
}


def _schema_errors(body: dict[str, Any]) -> list[str]:
    """`field must be X, got Y` for each field of the wrong type or missing."""
    return [f"{k} must be {what}, got " + (_short(body[k]) if k in body else "nothing")
            for k, (what, ok) in _FIELDS.items() if k not in body or not ok(body[k])]


def _short(v: Any, n: int = 60) -> str:
    r = repr(v)
    return r if len(r) <= n else r[:n - 3] + "..."


def _differences(old: Any, new: Any, where: str = "") -> list[str]:
    """Where two identities differ, as `path: state has X, config has Y`."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new)):
            out += _differences(old.get(k), new.get(k), f"{where}.{k}" if where else k)
        return out
    return [] if old == new else [f"{where}: state has {old!r}, config has {new!r}"]


def restore(law: ControlLaw, body: dict[str, Any], cfg: Config, path: str) -> None:
    """Put the state into a fresh law, closed loop from its first tick; StateError (nothing
    changed that matters: the law is not used) when a value is out of bounds."""
    n = cfg.rig.tanks
    try:
        law.controller.restore(body["controller"]["state"])
        for name in ("xhat", "dhat"):
            vals = body[name]
            if not (isinstance(vals, list) and len(vals) == n
                    and all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals)):
                raise ValueError(f"{name} must be {n} finite number(s), got {vals!r}")
        lo, hi = cfg.safety.y_min, cfg.safety.y_max
        bad = [v for v in body["xhat"] if not lo <= v <= hi]
        if bad:
            raise ValueError(f"xhat {bad} outside the plausible levels [{lo}, {hi}] cm")
    except (KeyError, TypeError, ValueError) as exc:
        raise StateError(f"state file {path}: out of bounds or malformed: {exc}") from None
    law.resume([float(v) for v in body["xhat"]], [float(v) for v in body["dhat"]])


class StateWriter(threading.Thread):
    """Writes the newest snapshot offered, off the control thread; a failure is said once."""

    def __init__(self, path: str, run: str, report) -> None:
        super().__init__(name="rigd-state", daemon=True)
        self.path, self.run_name, self.report = path, run, report
        self._cv = threading.Condition()
        self._snap: tuple[Snapshot, Config] | None = None
        self._closing = False
        self.written = 0
        self.last_ns = 0
        self._failed = False

    def offer(self, snap: Snapshot, cfg: Config) -> None:
        """The newest state and the config it runs under (a reload may have changed it)."""
        with self._cv:
            self._snap = (snap, cfg)
            self._cv.notify()

    def run(self) -> None:
        while True:
            with self._cv:
                while self._snap is None and not self._closing:
                    self._cv.wait()
                item, self._snap = self._snap, None
                if item is None:
                    return
            self.write_now(*item)

    def write_now(self, snap: Snapshot, cfg: Config) -> bool:
        try:
            write(self.path, document(snap, cfg, self.run_name))
        except (OSError, TypeError, ValueError) as exc:
            if not self._failed:
                self._failed = True
                self.report(snap.t, "warning", "state_write_failed",
                            f"cannot write the state file {self.path}: {exc}")
            return False
        self.written += 1
        self.last_ns = snap.wall_ns
        return True

    def close(self, final: tuple[Snapshot, Config] | None, timeout_s: float = 1.0) -> None:
        """Stop the thread (waited for at most timeout_s: a write stuck on a dead disk is left
        to the exit); write `final` (the state at the stop) if given."""
        with self._cv:
            self._closing, self._snap = True, None
            self._cv.notify()
        if self.is_alive():
            self.join(timeout_s)
            if self.is_alive():
                return  # the disk does not answer: the last state is not written either
        if final is not None:
            self.write_now(*final)

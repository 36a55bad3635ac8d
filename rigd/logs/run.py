"""A run as the log holds it: samples as numpy columns, events, applied commands and marks, the
stored config, and the run summary over any window, recomputed with the live run's own code
(rigd.logs.replay), so a number here is the number the daemon printed."""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from ..logs.read import Log, LogError

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

    from ..config import Config


class Event(NamedTuple):
    """One /rig/event: rig time [s], severity (info, warning, error), code, message."""

    t: float
    severity: str
    code: str
    message: str


class Command(NamedTuple):
    """An applied command (a `cmd_<method>` event): who sent it and its parameters as applied."""

    t: float
    method: str
    by: str
    params: dict[str, Any]


class Mark(NamedTuple):
    """An operator's note (`rigd ctl mark`, the page, a scheduled mark)."""

    t: float
    note: str
    by: str


def command_of(e: Event) -> Command | None:
    """The Command an event records, None if it is not a `cmd_` event. The message is
    `by WHO: {json}`; WHO is split at the first `: {` after which the rest is one JSON object
    (a client's name may hold `: {` itself)."""
    if not e.code.startswith("cmd_") or not e.message.startswith("by "):
        return None
    at = e.message.find(": {")
    while at >= 0:
        try:
            params = json.loads(e.message[at + 2:])
        except ValueError:
            at = e.message.find(": {", at + 1)
            continue
        if isinstance(params, dict):
            return Command(e.t, e.code[4:], e.message[3:at], params)
        break
    return Command(e.t, e.code[4:], e.message[3:], {})


@dataclass(frozen=True)
class Run:
    """One run's log (a file, or a split run's parts joined). Build it with load()."""

    log: Log

    # ---- what it is -------------------------------------------------------------------------
    @property
    def path(self) -> str:
        """The file or split directory read."""
        return self.log.path

    @property
    def name(self) -> str:
        """The run's name: its file or directory name without .mcap."""
        return Path(self.log.path.rstrip("/")).name.removesuffix(".mcap")

    @property
    def config(self) -> dict[str, Any]:
        """The run's resolved config as stored (plain data, every table as the run had it)."""
        return self.log.meta["config"]

    @property
    def toml(self) -> str:
        """The config files' text as the run loaded them."""
        return self.log.meta.get("toml", "")

    @property
    def controller(self) -> str:
        """The law configured at start (live switches: `laws` in summary())."""
        return str((self.config.get("controller") or {}).get("kind", "ablsmc"))

    @property
    def metadata(self) -> dict[str, Any]:
        """The run's [run] table (operator, rig, purpose, tags, note) as stored; {} for a log
        written before rigd had one. Text from the log: show it through rigd.console.shown."""
        meta = self.config.get("run")
        return dict(meta) if isinstance(meta, dict) else {}

    @property
    def tanks(self) -> int:
        return int((self.config.get("rig") or {}).get("tanks", 2))

    @property
    def rigd_version(self) -> str:
        return str(self.log.meta.get("rigd_version", ""))

    @property
    def created_utc(self) -> str:
        """When the run started (ISO 8601, UTC), as the daemon wrote it."""
        return str(self.log.meta.get("created_utc", ""))

    # ---- samples ----------------------------------------------------------------------------
    @property
    def samples(self) -> np.ndarray:
        """Every logged tick that checked out: a numpy structured array, one row a tick."""
        return self.log.samples

    @property
    def fields(self) -> tuple[str, ...]:
        return self.log.layout.names

    @property
    def t(self) -> np.ndarray:
        """Rig time [s] of each sample."""
        return self.log.samples["t"]

    def __getitem__(self, field: str) -> np.ndarray:
        """One field's column (`run["y1"]`); KeyError naming the fields the log has."""
        if field not in self.log.layout.names:
            raise KeyError(f"{field!r}: not a field of {self.path} (it has "
                           f"{', '.join(self.log.layout.names)})")
        return self.log.samples[field]

    def __len__(self) -> int:
        return len(self.log.samples)

    def units(self) -> dict[str, str]:
        """Each field's unit as today's record declares it ('' for a field it does not know:
        a law that is not installed, a log from another version)."""
        from ..runtime import record

        known = {n: f.unit for f in record.declared() for n in f.names(self.tanks)}
        return {n: known.get(n, "") for n in self.fields}

    def between(self, t0: float, t1: float) -> Run:
        """The same run with only the samples of rig time t0 <= t <= t1 (events all kept)."""
        s = self.log.samples
        keep = (s["t"] >= t0) & (s["t"] <= t1)
        return Run(replace(self.log, samples=s[keep]))

    def to_pandas(self) -> pd.DataFrame:
        """Every field as a DataFrame column, indexed by rig time `t` [s] (needs pandas)."""
        import pandas as pd

        s = self.log.samples
        df = pd.DataFrame({n: s[n] for n in self.fields if n != "t"},
                          index=pd.Index(s["t"], name="t"))
        df.attrs.update(path=self.path, controller=self.controller, units=self.units())
        return df

    # ---- what happened ----------------------------------------------------------------------
    @property
    def events(self) -> list[Event]:
        """Every logged event in order: state changes, phases, commands, trips, the ending."""
        return [Event(*e) for e in self.log.events]

    @property
    def commands(self) -> list[Command]:
        """Every command the loop applied, live or scheduled, in order."""
        return [c for c in map(command_of, self.events) if c is not None]

    @property
    def marks(self) -> list[Mark]:
        """The operator's notes, in order."""
        return [Mark(c.t, str(c.params.get("note", "")), c.by)
                for c in self.commands if c.method == "mark"]

    def time_of(self, name: str) -> float:
        """Rig time [s] of a named moment, for aligning runs: `valve` (the simulated coupling
        valve's opening, from the config; on a real rig mark it and use `mark:TEXT`),
        `mark:TEXT` (the first mark whose note contains TEXT), `cmd:METHOD` (the first such
        command), or an event code (its first occurrence). LogError if the run has none."""
        if name == "valve":
            d = self.config.get("driver") or {}
            at = (d.get("coupling") or {}).get("open_at_s") if d.get("kind") == "sim" else None
            if at is None:
                raise LogError(f"{self.path}: `valve` is the simulated rig's coupling opening "
                               f"(driver.coupling.open_at_s); this run's driver is "
                               f"{d.get('kind')!r}: mark the opening and align on mark:TEXT")
            return float(at)
        kind, _, what = name.partition(":")
        if kind == "mark" and what:
            hit = next((m.t for m in self.marks if what in m.note), None)
        elif kind == "cmd" and what:
            hit = next((c.t for c in self.commands if c.method == what), None)
        else:
            hit = next((e.t for e in self.events if e.code == name), None)
        if hit is None:
            raise LogError(f"{self.path}: no {name!r} in this run (event codes: "
                           f"{', '.join(sorted({e.code for e in self.events})) or 'none'})")
        return float(hit)

    # ---- results ----------------------------------------------------------------------------
    def config_model(self) -> Config:
        """The stored config validated by today's model (older logs migrated); LogError naming
        the field if it does not load (e.g. a law that is not installed here)."""
        from .recompute import config_of

        return config_of(self.log)

    def summary(self, window: Sequence[float] | None = None) -> dict[str, Any]:
        """The run summary (the --json object `rigd replay` prints). With window (t0, t1), the
        tank metrics are taken over rig time t0..t1 alone, as if the run began at t0: ss_eRMS
        over the whole window, ‖u‖2 sampled every [metrics] sample_s from t0."""
        from .recompute import summary_of

        return summary_of(self.log, None if window is None else
                          (float(window[0]), float(window[1])))

    def losses(self) -> list[str]:
        """What the log is missing or cannot vouch for, one line each; empty for a whole log."""
        return self.log.losses()


def load(path: str | Path) -> Run:
    """The run a path names: a log file, a split run's directory, or the name given to
    `--log` (X.mcap for the directory X/ a split run wrote). LogError if it is none, or if a
    directory holds several runs (load_all reads them all)."""
    from .parts import read_log

    return Run(read_log(path))


def load_all(paths: Iterable[str | Path]) -> list[Run]:
    """Every run the paths name, in order; the parts of a split run named one by one are
    joined into that run."""
    from .parts import read_logs

    return [Run(lg) for lg in read_logs([str(p) for p in paths])]

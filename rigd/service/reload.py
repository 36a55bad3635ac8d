"""SIGHUP: read the config again and apply what may change while the loop runs.

Live keys (docs/service.md): the references, the gains of every law's table, the [safety]
thresholds (not `enabled`, `watchdog_s`, `shutdown_s` or `on_log_failure`), the log's split,
retention and free-space settings, and the Rerun mode (the new stream started, then the old one
closed). Everything else needs a restart: a change to it is refused with an event naming the
keys, and the run goes on with the rest applied.

A reload takes the path a live command takes (rigd.api.commands.Controls): read, validated and
prepared on the service's helper thread, then queued on the loop's command path and applied by
the loop between two ticks, each an event `cmd_<method>` by "SIGHUP": a changed reference is a
`set_reference`, the active law's changed gains a `set_gains`, the rest one internal `retune`
(not open to clients). A command the loop refuses is an event `command_rejected`; the service
then still compares the next reload with what this one asked for.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable

if TYPE_CHECKING:
    from ..config import Config
    from .daemon import Service

LOG_LIVE = {"split_s", "split_mb", "keep_files", "keep_mb", "keep_s", "warn_free_mb",
            "stop_free_mb"}
SAFETY_FIXED = {"enabled", "watchdog_s", "shutdown_s", "on_log_failure"}  # read once, at start
BY = "SIGHUP"


def flat(d: Any, prefix: str = "") -> dict[str, Any]:
    """{"a.b.c": value} of a nested dict (lists are values)."""
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(flat(v, f"{prefix}.{k}" if prefix else k))
    return out


def live(key: str) -> bool:
    """May this dotted key change while the loop runs?"""
    section, _, rest = key.partition(".")
    first = rest.split(".", 1)[0]
    if section == "reference":
        return True
    if section == "controller":
        return first != "kind"  # gains of any law's table; a switch of law is a command
    if section == "safety":
        return first not in SAFETY_FIXED
    if section == "log":
        return first in LOG_LIVE
    if section == "rerun":
        return first == "mode"
    return False


def changes(old: Config, new: Config) -> tuple[list[str], list[str]]:
    """(live keys that changed, keys that changed but need a restart), sorted."""
    a = flat(old.model_dump(mode="json", by_alias=True))
    b = flat(new.model_dump(mode="json", by_alias=True))
    changed = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return [k for k in changed if live(k)], [k for k in changed if not live(k)]


def merged(old: Config, new: Config, keys: list[str]) -> Config:
    """old with the live sections of new that `keys` touch (what then runs)."""
    sections = {k.split(".", 1)[0] for k in keys}
    upd: dict[str, Any] = {}
    for s in sections:
        if s == "reference":
            upd[s] = new.reference
        elif s == "controller":  # a switch of law is refused: the kind stays
            upd[s] = new.controller.model_copy(update={"kind": old.controller.kind})
        elif s == "safety":
            upd[s] = new.safety.model_copy(update={k: getattr(old.safety, k)
                                                   for k in SAFETY_FIXED})
        elif s == "log":
            upd[s] = old.log.model_copy(update={k: getattr(new.log, k) for k in LOG_LIVE})
        elif s == "rerun":
            upd[s] = old.rerun.model_copy(update={"mode": new.rerun.mode})
    return old.model_copy(update=upd)


def reload(svc: Service, load: Callable[[], Config], sinks: list) -> None:
    """The whole of a SIGHUP, on the helper thread: events say what happened."""
    from ..api.commands import Busy
    from ..errors import ConfigError

    loop, old, t = svc.loop, svc.cfg, svc.t
    try:
        new = load()
    except ConfigError as exc:
        loop.event(t, "warning", "reload_failed", f"{BY}: config not reloaded, the run goes "
                   f"on unchanged: {exc}")
        return
    ok, refused = changes(old, new)
    if "log.split_s" in ok or "log.split_mb" in ok:
        log = next((s for s in sinks if s.name == "mcap"), None)
        if log is not None and not log.split_on and (new.log.split_s or new.log.split_mb):
            ok = [k for k in ok if k not in ("log.split_s", "log.split_mb")]
            refused += ["log.split_s/split_mb (a log begun as one file stays one)"]
    if refused:
        loop.event(t, "warning", "reload_refused", f"{BY}: not changed while running (a "
                   f"restart applies them): {', '.join(refused)}")
    if not ok:
        if not refused:
            loop.event(t, "info", "reloaded", f"{BY}: the config has not changed")
        return
    cfg = merged(old, new, ok)
    cmds, retune = _commands(svc, old, cfg, ok), Retune.of(svc, cfg, ok, sinks)
    c, t = svc.controls, svc.t  # the last tick before the queue: the next one applies them
    try:  # queued together: the next tick applies them all (Controls.submit_together)
        c.submit_together(cmds, None if retune is None else ("retune", retune), BY)
    except Busy as exc:  # the loop has not taken a queue's worth of commands: it is stuck
        if retune is not None:
            retune.cancel()
        loop.event(t, "warning", "reload_failed", f"{BY}: {exc}; none of it applies")
        return
    svc.cfg = cfg
    names = [m for m, _ in cmds] + (["retune"] if retune is not None else [])
    loop.event(t, "info", "reloaded", f"{BY}: {', '.join(ok)}: queued as {', '.join(names)} "
               f"(applied at the next tick)")


def _commands(svc: Service, old: Config, cfg: Config, keys: list[str]) -> list[tuple]:
    """The reload's set_reference and set_gains requests, as a client would send them."""
    out: list[tuple] = []
    for i in range(cfg.rig.tanks):
        name = f"tank{i + 1}"
        if any(k.startswith(f"reference.{name}.") or k == f"reference.{name}" for k in keys):
            spec = getattr(cfg.reference, name).model_dump(mode="json", by_alias=True)
            out.append(("set_reference", {"tank": i + 1, "signal": spec}))
    active = svc.controls.kind  # the law running now (an operator may have switched)
    gains = _changed_gains(old, cfg, active)
    if gains:
        out.append(("set_gains", {"gains": gains}))
    return out


def _changed_gains(old: Config, new: Config, kind: str) -> dict[str, Any]:
    """The gains of law `kind` that differ between two configs, by name."""
    a, b = (x.controller.table(kind).model_dump(mode="json") for x in (old, new))
    return {k: v for k, v in b.items() if a.get(k) != v}


class Retune:
    """The internal command of a reload: the safety thresholds, the log's split and retention,
    the Rerun mode, the tables of the laws not running; prepared here (a new Rerun stream
    started), applied whole by the loop (Controls, method `retune`)."""

    def __init__(self, svc: Service, cfg: Config, keys: list[str], sinks: list) -> None:
        self.svc, self.cfg, self.keys, self.sinks = svc, cfg, keys, sinks
        self.old_cfg = svc.cfg
        self.sections = {k.split(".", 1)[0] for k in keys}
        self.old_rerun: list = []
        self.new_rerun: list = []
        if "rerun" in self.sections:
            self._start_rerun()

    @classmethod
    def of(cls, svc: Service, cfg: Config, keys: list[str], sinks: list) -> "Retune | None":
        """None when the reload changes only references and the active law's gains."""
        active = svc.controls.kind
        rest = [k for k in keys if not k.startswith(("reference.", f"controller.{active}."))]
        return cls(svc, cfg, rest, sinks) if rest else None

    def model_dump(self, **_: Any) -> dict[str, Any]:
        """What its event says (Controls logs a command's params as JSON)."""
        flat_cfg = flat(self.cfg.model_dump(mode="json", by_alias=True))
        return {k: flat_cfg.get(k) for k in self.keys}

    def _start_rerun(self) -> None:
        from .. import build

        self.old_rerun = [s for s in self.sinks if s.name == "rerun"]
        off = self.cfg.model_copy(update={"log": self.cfg.log.model_copy(
            update={"enabled": False})})
        self.new_rerun = [s for s in build.sinks(off) if s.name == "rerun"]
        for s in self.new_rerun:
            s.start(self.svc.loop.event)

    def cancel(self) -> None:
        """Never applied: the streams it started are closed."""
        for s in self.new_rerun:
            self.svc.later(s.close)

    def apply(self, c, t: float) -> dict[str, Any]:
        """On the loop's thread, between two ticks: each step a few assignments."""
        from ..sinks.mcap import DiskGuard

        cfg, loop = self.cfg, c.loop
        if "safety" in self.sections:
            if c.sup is not None:
                c.sup.retune(cfg.safety)
            loop.set_ramp_down(cfg.safety.ramp_down_s)
        if "controller" in self.sections:  # the laws not running: their changed gains
            from rigd.control import controllers

            for kind, ctrl in c.laws.items():
                changed = _changed_gains(self.old_cfg, cfg, kind) if kind != c.kind else {}
                if changed:
                    ctrl.set_gains(controllers.law(kind).gains_with(ctrl.gains, changed))
        if "log" in self.sections:
            lg = cfg.log
            disk = DiskGuard(lg.warn_free_mb, lg.stop_free_mb) if lg.stop_free_mb > 0 else None
            for s in self.sinks:
                if s.name == "mcap":
                    s.retune(lg.split(), disk)
        if "rerun" in self.sections:
            old, new = self.old_rerun, self.new_rerun
            loop.sinks[:] = [s for s in loop.sinks if s not in old] + new
            self.sinks[:] = [s for s in self.sinks if s not in old] + new  # closed at the end
            for s in old:
                self.svc.later(s.close)
        c.cfg = c.cfg.model_copy(update={s: getattr(cfg, s) for s in self.sections})
        return {"keys": self.keys}

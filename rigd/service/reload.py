"""SIGHUP: read the config again and apply what may change while the loop runs.

Live keys (docs/service.md): the references, the gains of every law's table (the active law
takes them through Controller.set_gains, validated by its model), the [safety] thresholds
(Supervisor.retune; not `enabled` or `watchdog_s`), the log's split, retention and free-space
settings, and the Rerun mode (the old stream closed, the new one started). Everything else
needs a restart: a change to it is refused with an event naming the keys, and the run goes on
with the rest applied.

The work is split like a live command's: parsing, validating and preparing (a new Rerun sink
started, new reference objects) on the service's helper thread; the swap itself queued for the
loop (Service.submit), which runs it between two ticks on the control thread.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable

if TYPE_CHECKING:
    from ..config import Config
    from ..loop import Loop
    from .daemon import Service

LOG_LIVE = {"split_s", "split_mb", "keep_files", "keep_mb", "keep_s", "warn_free_mb",
            "stop_free_mb"}
SAFETY_FIXED = {"enabled", "watchdog_s"}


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
    from ..errors import ConfigError

    loop, old, t = svc.loop, svc.cfg, svc.t
    try:
        new = load()
    except ConfigError as exc:
        loop.event(t, "warning", "reload_failed", f"SIGHUP: config not reloaded, the run goes "
                   f"on unchanged: {exc}")
        return
    ok, refused = changes(old, new)
    if "log.split_s" in ok or "log.split_mb" in ok:
        log = next((s for s in sinks if s.name == "mcap"), None)
        if log is not None and not log.split_on and (new.log.split_s or new.log.split_mb):
            ok = [k for k in ok if k not in ("log.split_s", "log.split_mb")]
            refused += ["log.split_s/split_mb (a log begun as one file stays one)"]
    if refused:
        loop.event(t, "warning", "reload_refused", f"SIGHUP: not changed while running (a "
                   f"restart applies them): {', '.join(refused)}")
    if not ok:
        if not refused:
            loop.event(t, "info", "reloaded", "SIGHUP: the config has not changed")
        return
    cfg = merged(old, new, ok)
    apply = _prepare(svc, cfg, ok, sinks)

    def swap(lp: Loop, tk: float) -> None:
        for step in apply:
            step(lp)
        svc.cfg = cfg
        lp.event(tk, "info", "reloaded", f"SIGHUP: applied {', '.join(ok)}")
    svc.submit(swap)


def _prepare(svc: Service, cfg: Config, keys: list[str], sinks: list) -> list[Callable]:
    """The steps of the swap, each cheap: what can be built beforehand is built here."""
    from .. import build
    from .daemon import Shifted

    sections = {k.split(".", 1)[0] for k in keys}
    steps: list[Callable] = []
    if "reference" in sections:
        refs = [Shifted(r, svc.ref_offset_s) if svc.ref_offset_s else r
                for r in build.references(cfg)]

        def references(lp: Loop) -> None:
            lp.refs[:] = refs  # the loop's own list: it reads it each tick
        steps.append(references)
    if any(k.startswith(f"controller.{cfg.controller.kind}.") for k in keys):  # active law
        gains = cfg.controller.gains()
        steps.append(lambda lp: lp.law.controller.set_gains(gains))
    if "safety" in sections:
        steps.append(lambda lp: lp.supervisor.retune(cfg.safety) if lp.supervisor else None)
    if "log" in sections:
        from ..sinks.mcap import DiskGuard

        lg = cfg.log
        disk = DiskGuard(lg.warn_free_mb, lg.stop_free_mb) if lg.stop_free_mb > 0 else None
        for s in sinks:
            if s.name == "mcap":
                steps.append(lambda lp, s=s: s.retune(lg.split(), disk))
    if "rerun" in sections:
        steps.append(_rerun_swap(svc, cfg, sinks))
    return steps


def _rerun_swap(svc: Service, cfg: Config, sinks: list) -> Callable:
    """The new Rerun stream started now (off the tick), the old one closed after the swap."""
    from .. import build

    old = [s for s in sinks if s.name == "rerun"]
    new = [s for s in build.sinks(cfg.model_copy(update={"log": cfg.log.model_copy(
        update={"enabled": False})})) if s.name == "rerun"]
    for s in new:
        s.start(svc.loop.event)

    def swap(lp: Loop) -> None:
        lp.sinks[:] = [s for s in lp.sinks if s not in old] + new
        sinks[:] = [s for s in sinks if s not in old] + new  # closed at the end of the run
        for s in old:
            svc.later(s.close)
    return swap

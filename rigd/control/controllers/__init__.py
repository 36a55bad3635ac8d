"""The control laws, found by kind (python-can's BACKENDS, ros2_control's pluginlib): the
built-ins below, or third-party ones registered in the entry-point group `rigd.controllers`,
each entry point naming a `Law` (controllers/base.py). Adding a law is one module and one line
here, or one entry point; the config schema, build.py, tools and tests take the kinds from here,
and the record takes its law fields from record_fields() (docs/contributing.md).
"""

from __future__ import annotations

import importlib
from functools import cache
from importlib.metadata import entry_points

from .base import Controller, Law, LawField
from ...errors import RigdError

BUILTIN = {
    "ablsmc": "rigd.control.controllers.ablsmc:LAW",
    "asmc": "rigd.control.controllers.asmc:LAW",
    "dobsmc35": "rigd.control.controllers.dobsmc:LAW_35",
    "dobsmc36": "rigd.control.controllers.dobsmc:LAW_36",
    "ndosmc": "rigd.control.controllers.dobsmc:LAW_NDO",
    "pi": "rigd.control.controllers.pi:LAW",
    "open_loop": "rigd.control.controllers.open_loop:LAW",
}
GROUP = "rigd.controllers"


class UnknownLaw(RigdError, LookupError):
    """No built-in law and no installed entry point has this kind."""


def _load(target: str) -> Law:
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


@cache
def kinds() -> tuple[str, ...]:
    """Every known kind: the built-ins in their order, then installed plugins by name."""
    plugins = sorted({ep.name for ep in entry_points(group=GROUP)} - set(BUILTIN))
    return (*BUILTIN, *plugins)


def tracking() -> tuple[str, ...]:
    """The kinds that track a reference (feedback laws), in kinds() order."""
    return tuple(k for k in kinds() if law(k).feedback)


@cache
def law(kind: str) -> Law:
    """The Law of `kind`; UnknownLaw names the known kinds."""
    if kind in BUILTIN:
        found = _load(BUILTIN[kind])
    else:
        eps = [ep for ep in entry_points(group=GROUP) if ep.name == kind]
        if not eps:
            raise UnknownLaw(f"unknown controller kind {kind!r}; known: {', '.join(kinds())}")
        found = eps[0].load()
    if not isinstance(found, Law) or found.kind != kind:
        raise UnknownLaw(f"controller kind {kind!r}: its entry point gives {found!r}, not a "
                         f"Law of that kind (rigd.control.controllers.base.Law)")
    return found


@cache
def record_fields() -> tuple[LawField, ...]:
    """The law fields of the record: every known law's, each name once, in kind order. One
    schema for the whole run whichever law is active (a live switch keeps the log's schema);
    a field the active law lacks is NaN. Laws that share a name share a column (beta)."""
    out: dict[str, LawField] = {}
    for kind in kinds():
        for f in law(kind).record:
            seen = out.setdefault(f.name, f)
            if seen.per_tank != f.per_tank:
                raise UnknownLaw(f"controller kind {kind!r}: record field {f.name!r} is "
                                 f"{'per tank' if f.per_tank else 'scalar'}, but another law "
                                 f"declares it {'per tank' if seen.per_tank else 'scalar'}")
    return tuple(out.values())


__all__ = ["BUILTIN", "Controller", "GROUP", "Law", "LawField", "UnknownLaw", "kinds", "law",
           "record_fields", "tracking"]

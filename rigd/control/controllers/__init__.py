"""The control laws, found by kind (python-can's BACKENDS, ros2_control's pluginlib): the
built-ins below, or third-party ones registered in the entry-point group `rigd.controllers`,
each entry point naming a `Law` (controllers/base.py). Adding a law is one module and one line
here, or one entry point; the config schema, build.py, tools and tests take the kinds from here.
"""

from __future__ import annotations

import importlib
from functools import cache
from importlib.metadata import entry_points

from .base import Controller, Law

BUILTIN = {
    "ablsmc": "rigd.control.controllers.ablsmc:LAW",
    "asmc": "rigd.control.controllers.asmc:LAW",
    "dobsmc35": "rigd.control.controllers.dobsmc:LAW_35",
    "dobsmc36": "rigd.control.controllers.dobsmc:LAW_36",
    "ndosmc": "rigd.control.controllers.dobsmc:LAW_NDO",
}
GROUP = "rigd.controllers"


class UnknownLaw(LookupError):
    """No built-in law and no installed entry point has this kind."""


def _load(target: str) -> Law:
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


@cache
def kinds() -> tuple[str, ...]:
    """Every known kind: the built-ins in their order, then installed plugins by name."""
    plugins = sorted({ep.name for ep in entry_points(group=GROUP)} - set(BUILTIN))
    return (*BUILTIN, *plugins)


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


__all__ = ["BUILTIN", "Controller", "GROUP", "Law", "UnknownLaw", "kinds", "law"]

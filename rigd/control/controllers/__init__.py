"""The control laws, found by kind (python-can's BACKENDS, ros2_control's pluginlib): the
built-ins below, or third-party ones registered in the entry-point group `rigd.controllers`,
each entry point naming a `Law` (controllers/base.py), both through rigd.plugins.Registry.
Adding a law is one module and one line here, or one entry point; the config schema, build.py, tools and tests take the kinds from here,
and the record takes its law fields from record_fields() (docs/contributing.md).
"""

from __future__ import annotations

from functools import cache

from .base import Controller, Law, LawField
from ...errors import EXIT_USAGE, RigdError
from ...plugins import Registry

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
    """No built-in law and no installed entry point has this kind, or its entry is no Law:
    bad input (exit 2)."""

    exit_code = EXIT_USAGE


REGISTRY: Registry[Law] = Registry("controller", GROUP, BUILTIN, Law, UnknownLaw)


def kinds() -> tuple[str, ...]:
    """Every known kind: the built-ins in their order, then installed plugins by name."""
    return REGISTRY.kinds()


def tracking() -> tuple[str, ...]:
    """The kinds that track a reference (feedback laws), in kinds() order."""
    return tuple(k for k in kinds() if law(k).feedback)


def law(kind: str) -> Law:
    """The Law of `kind`; UnknownLaw names the known kinds."""
    return REGISTRY.get(kind)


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


__all__ = ["BUILTIN", "Controller", "GROUP", "Law", "LawField", "REGISTRY", "UnknownLaw", "kinds",
           "law", "record_fields", "tracking"]

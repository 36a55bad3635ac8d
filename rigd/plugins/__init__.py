"""rigd's plugins found by kind: one Registry per sort of plugin (the control laws in
rigd.control.controllers, the rig drivers in rigd.drivers). A kind is a built-in, named by a
"module:attribute" target, or a third-party one, named by an entry point of the registry's
group (importlib.metadata, python-can's `can.interface` is the model). Both take the same
path: loaded on first use, checked to be what the registry holds and of the kind asked for,
and an unknown kind is an error that lists the known ones."""

from __future__ import annotations

import importlib
from functools import cache
from importlib.metadata import entry_points
from typing import Any, Callable, Generic, TypeVar

from ..console import shown

T = TypeVar("T")


class Registry(Generic[T]):
    """Kinds of one sort of plugin: `builtin` (kind -> "module:attribute", read when first
    asked, so a line added before then counts) and the entry points of `group`. An entry must
    be an instance of `base` (laws), or a subclass of it if `subclass` (drivers), whose `kind`
    is its name, and pass `check` (None, or what is wrong); else `error` is raised."""

    def __init__(self, what: str, group: str, builtin: dict[str, str], base: type,
                 error: type[Exception], check: Callable[[Any], str | None] | None = None,
                 subclass: bool = False) -> None:
        self.what, self.group, self.builtin, self.base = what, group, builtin, base
        self.error, self.check, self.subclass = error, check, subclass
        self._kinds: tuple[str, ...] | None = None
        self._found: dict[str, T] = {}

    def _plugins(self) -> dict[str, Any]:
        return {ep.name: ep for ep in _installed().select(group=self.group)}

    def kinds(self) -> tuple[str, ...]:
        """Every known kind: the built-ins in their order, then installed plugins by name."""
        if self._kinds is None:
            self._kinds = (*self.builtin, *sorted(set(self._plugins()) - set(self.builtin)))
        return self._kinds

    def get(self, kind: str) -> T:
        """The entry of `kind`, loaded and checked once; `error` names the known kinds."""
        found = self._found.get(kind)
        if found is None:
            found = self._found[kind] = self._load(kind)
        return found

    def _load(self, kind: str) -> T:
        if kind in self.builtin:
            module, _, name = self.builtin[kind].partition(":")
            found = getattr(importlib.import_module(module), name)
            where = f"its built-in entry {self.builtin[kind]}"
        else:
            ep = self._plugins().get(kind)
            if ep is None:
                raise self.error(f"unknown {self.what} kind {kind!r}; known: "
                                 f"{', '.join(self.kinds())}")
            where = f"its entry point {ep.value} (group {self.group})"
            try:
                found = ep.load()
            except Exception as exc:  # noqa: BLE001 - a third party's import, reported whole
                raise self.error(f"{self.what} kind {kind!r}: {where} does not load: "
                                 f"{type(exc).__name__}: {shown(str(exc), 300)}") from None
        try:
            problem = self._problem(kind, found)
        except Exception as exc:  # noqa: BLE001 - a third party's attribute that raises
            problem = f"cannot be checked: {type(exc).__name__}: {shown(str(exc), 300)}"
        if problem:
            raise self.error(f"{self.what} kind {kind!r}: {where} {problem}")
        return found

    def _problem(self, kind: str, found: Any) -> str | None:
        """What is wrong with `found` as the entry of `kind`, or None."""
        is_base = (isinstance(found, type) and issubclass(found, self.base) if self.subclass
                   else isinstance(found, self.base))
        if not is_base or getattr(found, "kind", None) != kind:
            return (f"gives {_named(found)}, not a {'subclass of ' if self.subclass else ''}"
                    f"{_named(self.base)} of that kind")
        problem = self.check(found) if self.check is not None else None
        return f"gives {_named(found)}: {problem}" if problem else None


@cache
def _installed() -> Any:  # EntryPoints (SelectableGroups before Python 3.12)
    """Every installed entry point, read once per process for all the registries: each read
    scans every distribution on sys.path (~13 ms in rigd's environment)."""
    return entry_points()


def _named(obj: Any) -> str:
    """A class or function by its dotted name, anything else as an instance of its type: never
    the object's own repr, which a third party writes."""
    if isinstance(obj, type) or callable(obj) and hasattr(obj, "__qualname__"):
        return f"{getattr(obj, '__module__', '?')}.{obj.__qualname__}"
    return f"a {_named(type(obj))}"

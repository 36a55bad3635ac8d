"""The modules of the control tick, optionally compiled by Cython from their own source.

`tools/compile.py` (run by `tools/setup.sh`) builds each module below into an extension beside
its .py: the same source, so the same arithmetic and the same bits (a test holds a compiled
run equal to a pure one), at about 2.4x the speed on Table 3. The hot numerics carry the hints
Cython reads (`x: float` locals, `cython.cimports.libc.math`, `@cython.cclass`); in plain
Python they change nothing. Python imports an extension before a .py of the same name; the
finder installed here decides instead:
- RIGD_PURE=1 in the environment: always the .py (to compare, or to debug with pdb);
- an extension older than its .py (the source was edited or pulled since the build): the .py,
  with one warning, so a stale build never runs code that is not in the source;
- otherwise the extension.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODULES = (  # everything a simulated tick runs, from the clock to the sink hand-off, and the
    # estimator (70) that `rigd identify` runs over a log
    "rigd.runtime.loop", "rigd.safety.supervisor", "rigd.safety.sensors", "rigd.safety.command",
    "rigd.runtime.clock", "rigd.runtime.timing", "rigd.runtime.record", "rigd.runtime.way_out",
    "rigd.control.law", "rigd.control.model", "rigd.control.observer", "rigd.control.signals",
    "rigd.control.metrics", "rigd.control.controllers.base", "rigd.control.controllers.ablsmc",
    "rigd.control.controllers.asmc", "rigd.control.controllers.dobsmc",
    "rigd.control.controllers.pi", "rigd.control.controllers.open_loop",
    "rigd.sinks.base", "rigd.sinks.mcap", "rigd.sinks.encoding",
    "rigd.drivers.base", "rigd.drivers.sim.plant", "rigd.drivers.sim.driver", "rigd.drivers.sim.faults",
    "rigd.control.estimator",
)


PACKAGE_DIRS = {"rigd.drivers": "drivers"}  # pyproject's package-dir: rigd.drivers is drivers/


def source(name: str) -> Path:
    """The .py of module `name` in the checkout."""
    for pkg, folder in PACKAGE_DIRS.items():
        if name.startswith(pkg + "."):
            return ROOT.joinpath(folder, *name[len(pkg) + 1:].split(".")).with_suffix(".py")
    return ROOT.joinpath(*name.split(".")).with_suffix(".py")


def extension(name: str) -> Path | None:
    """The built extension of module `name`, if there is one."""
    base = source(name).with_suffix("")
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        p = base.with_name(base.name + suffix)
        if p.exists():
            return p
    return None


def cimported(name: str) -> list[str]:
    """The rigd modules whose .pxd module `name`'s .pxd cimports, transitively, in the order
    found (the types it calls as C: their layout is compiled into it and checked on import)."""
    out: list[str] = []
    todo = [name]
    while todo:
        pxd = source(todo.pop(0)).with_suffix(".pxd")
        if not pxd.exists():
            continue
        for line in pxd.read_text().splitlines():
            words = line.split()
            if len(words) >= 3 and words[0] == "from" and words[2] == "cimport" \
                    and words[1].startswith("rigd.") and words[1] not in out \
                    and words[1] != name:  # not Cython's own (posix.time)
                out.append(words[1])
                todo.append(words[1])
    return out


def declarations(name: str) -> list[Path]:
    """The .pxd of module `name` (its compiled class's fields and C methods), if it has one,
    and the .pxd files it cimports, transitively: a change there rebuilds it too."""
    pxds = [source(m).with_suffix(".pxd") for m in (name, *cimported(name))]
    return [p for p in pxds if p.exists()]


def checkout() -> bool:
    """rigd runs from a source checkout (an editable install), where a source can be edited
    after its build; an installed wheel's extensions were built from the sources beside them
    (and pip gives both the time of the install, in no set order, so mtimes say nothing)."""
    return (ROOT / "pyproject.toml").is_file()


def up_to_date(name: str) -> bool:
    """Module `name` has a built extension no older than its source and its declarations, and
    so has every tick module it cimports (in a checkout; an installed extension always is)."""
    ext = extension(name)
    if ext is None:
        return False
    if not _CHECKOUT:
        return True
    newest = max(p.stat().st_mtime for p in [source(name), *declarations(name)])
    # a module it cimports that would load from its source (stale, or never built) has no C
    # type for this one's compiled code to check on import ("size changed"): both load so
    return ext.stat().st_mtime >= newest and all(
        up_to_date(m) for m in cimported(name) if m in MODULES)


_CHECKOUT = checkout()


def extensions(names: tuple[str, ...] | list[str], build_dir: Path) -> list:
    """The Cython extensions of tick modules `names`, for setuptools: the one build of the tick,
    used by the package's build (setup.py) and by tools/compile.py's rebuild in place. Cython
    finds a module's .pxd by its dotted name, but rigd.drivers is the folder drivers/
    (pyproject's package-dir), so build_dir/pxd/rigd/drivers links to it."""
    from Cython.Build import cythonize
    from setuptools import Extension

    tree = build_dir / "pxd"
    for pkg, folder in PACKAGE_DIRS.items():
        link = tree.joinpath(*pkg.split("."))
        link.parent.mkdir(parents=True, exist_ok=True)
        (link.parent / "__init__.py").touch()
        if not link.is_symlink():
            link.symlink_to(ROOT / folder, target_is_directory=True)
    exts = [Extension(n, [str(source(n).relative_to(ROOT))], extra_compile_args=flags())
            for n in names]
    return cythonize(exts, build_dir=str(build_dir / "cython"), quiet=True,
                     nthreads=os.cpu_count() or 1, include_path=[str(tree)],
                     compiler_directives={"language_level": 3})


def flags() -> list[str]:
    """The C compiler's flags after Python's own (`-g -O3`): no debug information and -O2, which
    build the tick in 60% of the time and run it as fast (python -m benchmarks tick); an -O level
    in $CFLAGS is kept (a test's quick -O0 build)."""
    return ["-g0"] + ([] if "-O" in os.environ.get("CFLAGS", "") else ["-O2"])


def pure() -> bool:
    return os.environ.get("RIGD_PURE", "") not in ("", "0")


class _Finder:
    """Meta-path finder: the .py of a listed module when pure() or its extension is stale."""

    warned: set[str] = set()

    def find_spec(self, name: str, path=None, target=None):
        if name not in MODULES or extension(name) is None:
            return None  # not a tick module, or nothing built: the normal finders decide
        src = source(name)
        if not pure():
            if up_to_date(name):
                return None  # the normal finders take the extension
            if name not in self.warned:
                self.warned.add(name)
                print(f"rigd: the compiled {name} is older than {src.relative_to(ROOT)} or a "
                      f"module it cimports; "
                      f"running the source (bash tools/setup.sh rebuilds)", file=sys.stderr)
        loader = importlib.machinery.SourceFileLoader(name, str(src))
        return importlib.util.spec_from_file_location(name, src, loader=loader)


def install() -> None:
    """Put the finder first on sys.meta_path (once); rigd calls this on import."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())


def status() -> dict[str, object]:
    """How the tick modules imported so far run (compiled or source): for the summary and the
    benchmark's header."""
    loaded = [sys.modules[n] for n in MODULES if n in sys.modules]
    compiled = sum(type(getattr(m, "__loader__", None)) is importlib.machinery.ExtensionFileLoader
                   for m in loaded)
    return {"compiled": compiled, "source": len(loaded) - compiled, "pure_forced": pure()}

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
import stat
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
        for m in _cimports(source(todo.pop(0)).with_suffix(".pxd")):
            if m not in out and m != name:
                out.append(m)
                todo.append(m)
    return out


_PARSED: dict[Path, tuple[tuple[int, int], list[str]]] = {}  # pxd -> (its version, cimports)


def _cimports(pxd: Path) -> list[str]:
    """The rigd modules one .pxd cimports itself (not Cython's own: posix.time), read once per
    version of the file (mtime and size): every tick module's import asks for them."""
    try:
        st = pxd.stat()
    except OSError:
        return []
    version = (st.st_mtime_ns, st.st_size)
    hit = _PARSED.get(pxd)
    if hit is not None and hit[0] == version:
        return hit[1]
    found = []
    for line in pxd.read_text().splitlines():
        words = line.split()
        if len(words) >= 3 and words[0] == "from" and words[2] == "cimport" \
                and words[1].startswith("rigd.") and words[1] not in found:
            found.append(words[1])
    _PARSED[pxd] = (version, found)
    return found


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
    # a module it cimports that would load from its source (stale, or never built) has no C
    # type for this one's compiled code to check on import ("size changed"): both load so
    for m in [name, *(m for m in cimported(name) if m in MODULES)]:
        built = ext if m == name else extension(m)
        if built is None or built.stat().st_mtime < max(
                p.stat().st_mtime for p in [source(m), *declarations(m)]):
            return False
    return True


_CHECKOUT = checkout()


def extensions(names: tuple[str, ...] | list[str], build_dir: Path) -> list:
    """The Cython extensions of tick modules `names`, for setuptools: the one build of the tick,
    used by the package's build (setup.py) and by tools/compile.py's rebuild in place, each
    translated again (they are to be compiled, and a .c newer than its source can still be
    stale: a copied or checked-out file's mtime). Cython finds a module's .pxd by its dotted
    name, but rigd.drivers is the folder drivers/ (pyproject's package-dir), so
    build_dir/pxd/rigd/drivers links to it."""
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
    return cythonize(exts, build_dir=str(build_dir / "cython"), quiet=True, force=True,
                     nthreads=os.cpu_count() or 1, include_path=[str(tree)],
                     compiler_directives={"language_level": 3})


def largest_first(exts: list) -> list:
    """The extensions, the largest generated C first: build_ext hands the list out in order to
    one compiler a core, so the small ones fill the end instead of a large one compiling last,
    alone (setup.py and tools/compile.py alike)."""
    return sorted(exts, key=lambda e: -os.path.getsize(ROOT / e.sources[0]))


def flags() -> list[str]:
    """The C compiler's flags after Python's own (`-g -O3`): no debug information and -O2, which
    build the tick in 60% of the time and run it as fast (python -m benchmarks tick); an -O level
    in $CFLAGS is kept (a test's quick -O0 build)."""
    return ["-g0"] + ([] if "-O" in os.environ.get("CFLAGS", "") else ["-O2"])


def digest(name: str) -> str:
    """What module `name`'s extension is compiled from: its source, the .pxd files it reads and
    $CFLAGS, by content (an mtime says nothing of a copied or checked-out file)."""
    import hashlib

    h = hashlib.sha256(os.environ.get("CFLAGS", "").encode())
    for p in [source(name), *declarations(name)]:
        h.update(b"\0" + str(p.relative_to(ROOT)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def record(name: str, built: Path, inputs: str, build_dir: Path) -> None:
    """Note in build_dir/stamps, by the extension's own content, that the extension at `built`
    is module `name` compiled from `inputs` (digest(), taken before the compile): every build
    notes its own, so a copy of it (an editable install's, in place) is known too."""
    import json

    stamp = build_dir / "stamps" / f"{_sha256(built)}.json"
    stamp.parent.mkdir(parents=True, exist_ok=True)
    tmp = stamp.with_name(f".{stamp.name}.{os.getpid()}")  # a new file, then renamed over:
    tmp.write_text(json.dumps({"module": name, "inputs": inputs}) + "\n")  # whatever stood
    os.replace(tmp, stamp)  # at stamp (a FIFO, a symlink) is replaced, never written through


_STAMP_MAX = 64 * 1024  # a note is ~150 bytes


def _read_stamp(path: Path) -> str:
    """The note's text; OSError unless it is a regular file (not followed if a symlink) of at
    most _STAMP_MAX bytes: a FIFO, /dev/zero or a huge file is no note, and never blocks."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_size > _STAMP_MAX:
            raise OSError(f"{path}: not a note")
        return os.read(fd, _STAMP_MAX + 1).decode()
    finally:
        os.close(fd)


def prebuilt(name: str, inputs: str, build_dir: Path) -> Path | None:
    """Module `name`'s extension beside its source if a build noted this very file (record())
    compiled from `inputs`, the sources as they are now; else None. The package's build copies
    it instead of compiling the same C again, and never one compiled from other sources."""
    import json

    ext = extension(name)
    if ext is None:
        return None
    try:
        stamp = json.loads(_read_stamp(build_dir / "stamps" / f"{_sha256(ext)}.json"))
    except (OSError, ValueError, RecursionError):  # no note, or not one: compiled again
        return None
    ok = isinstance(stamp, dict) and stamp.get("module") == name and stamp.get("inputs") == inputs
    return ext if ok else None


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

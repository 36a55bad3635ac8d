"""The package's build: pyproject.toml holds the metadata; this adds the compiled tick.

`pip install .` (or a wheel built from the checkout) compiles the tick's modules (rigd/accel.py
MODULES) with Cython beside their sources, so an installed rigd runs the compiled tick without a
checkout. An extension beside its source that a build noted compiled from the sources as they
are now (tools/compile.py's, an editable install's: rigd/accel.py prebuilt()) is copied instead
of compiled again. Where no C compiler works the build goes on without them: rigd then runs the
same source as plain Python, and its start-up line and summary say so ("tick modules: 0
compiled").
"""

import importlib.util
import os
import shutil
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent

# rigd/accel.py is stdlib-only: loaded by path, so the build needs none of rigd's dependencies
_spec = importlib.util.spec_from_file_location("_rigd_accel", ROOT / "rigd" / "accel.py")
accel = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(accel)
BUILD = ROOT / "build"
INPUTS = {n: accel.digest(n) for n in accel.MODULES}  # what each is compiled from, now
PREBUILT = {n: p for n in accel.MODULES if (p := accel.prebuilt(n, INPUTS[n], BUILD))}


class OptionalBuildExt(build_ext):
    """build_ext that falls back to plain Python where compiling fails (no C compiler)."""

    def finalize_options(self) -> None:
        super().finalize_options()
        if self.parallel is None:  # one compiler per core: the tick is 25 modules
            self.parallel = os.cpu_count() or 1
        self.force = True  # what is not PREBUILT is compiled, whatever the mtimes say

    def build_extensions(self) -> None:
        """Cython translates the modules to compile, here rather than when setup.py is loaded
        (pip loads it for each hook); a PREBUILT one's entry keeps its .py, never compiled."""
        todo = [e for e in self.extensions if e.name not in PREBUILT]
        translated = {e.name: e for e in accel.extensions([e.name for e in todo], BUILD)} \
            if todo else {}
        for ext in todo:
            c = translated[ext.name]
            ext.sources, ext.depends = c.sources, c.depends
            ext.extra_compile_args = c.extra_compile_args
        self.extensions = accel.largest_first(self.extensions)  # a PREBUILT one is its .py
        super().build_extensions()

    def run(self) -> None:
        try:
            super().run()
        except Exception as exc:  # distutils' CompileError, PlatformError, a missing cc
            self._fallback(exc)

    def build_extension(self, ext) -> None:
        out = Path(self.get_ext_fullpath(ext.name))
        if ext.name in PREBUILT:  # compiled from these very sources already: the same file
            out.parent.mkdir(parents=True, exist_ok=True)
            if not out.exists() or not out.samefile(PREBUILT[ext.name]):
                shutil.copy2(PREBUILT[ext.name], out)
            return
        try:
            super().build_extension(ext)
        except Exception as exc:
            self._fallback(exc, ext.name)
            return
        if out.is_file():
            accel.record(ext.name, out, INPUTS[ext.name], BUILD)

    @staticmethod
    def _fallback(exc: Exception, name: str = "the tick") -> None:
        print(f"rigd build: {name} not compiled ({type(exc).__name__}: {exc}); "
              "rigd runs it as plain Python", file=sys.stderr)


setup(ext_modules=[Extension(n, [str(accel.source(n).relative_to(ROOT))]) for n in accel.MODULES],
      cmdclass={"build_ext": OptionalBuildExt})

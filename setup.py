"""The package's build: pyproject.toml holds the metadata; this adds the compiled tick.

`pip install .` (or a wheel built from the checkout) compiles the tick's modules (rigd/accel.py
MODULES) with Cython beside their sources, so an installed rigd runs the compiled tick without a
checkout. Where no C compiler works the build goes on without them: rigd then runs the same
source as plain Python, and its start-up line and summary say so ("tick modules: 0 compiled").
"""

import importlib.util
import os
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent

# rigd/accel.py is stdlib-only: loaded by path, so the build needs none of rigd's dependencies
_spec = importlib.util.spec_from_file_location("_rigd_accel", ROOT / "rigd" / "accel.py")
accel = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(accel)


class OptionalBuildExt(build_ext):
    """build_ext that falls back to plain Python where compiling fails (no C compiler)."""

    def finalize_options(self) -> None:
        super().finalize_options()
        if self.parallel is None:  # one compiler per core: the tick is 25 modules
            self.parallel = os.cpu_count() or 1

    def run(self) -> None:
        try:
            super().run()
        except Exception as exc:  # distutils' CompileError, PlatformError, a missing cc
            self._fallback(exc)

    def build_extension(self, ext) -> None:
        try:
            super().build_extension(ext)
        except Exception as exc:
            self._fallback(exc, ext.name)

    @staticmethod
    def _fallback(exc: Exception, name: str = "the tick") -> None:
        print(f"rigd build: {name} not compiled ({type(exc).__name__}: {exc}); "
              "rigd runs it as plain Python", file=sys.stderr)


setup(ext_modules=accel.extensions(accel.MODULES, ROOT / "build"),
      cmdclass={"build_ext": OptionalBuildExt})

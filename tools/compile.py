"""Compile the tick's modules (rigd.accel.MODULES) with Cython, in place, beside their sources.

    .venv/bin/python tools/compile.py [--force] [--clean]

Optional: without Cython or a C compiler rigd runs the same code as plain Python, slower. Only
modules whose source is newer than their extension are rebuilt. Generated C goes to build/.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rigd import accel  # noqa: E402


def clean() -> int:
    n = 0
    for name in accel.MODULES:
        ext = accel.extension(name)
        if ext is not None:
            ext.unlink()
            n += 1
    print(f"compile: removed {n} extension(s)")
    return 0


def pxd_tree() -> Path:
    """Where Cython finds the .pxd of a module by its dotted name: the checkout itself, but
    rigd.drivers is the folder drivers/ (pyproject's package-dir), so build/pxd/rigd/drivers
    links to it."""
    tree = ROOT / "build" / "pxd"
    for pkg, folder in accel.PACKAGE_DIRS.items():
        link = tree.joinpath(*pkg.split("."))
        link.parent.mkdir(parents=True, exist_ok=True)
        (link.parent / "__init__.py").touch()
        if not link.is_symlink():
            link.symlink_to(ROOT / folder, target_is_directory=True)
    return tree


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force", action="store_true", help="rebuild every module")
    ap.add_argument("--clean", action="store_true", help="remove the extensions and stop")
    args = ap.parse_args(argv)
    if args.clean:
        return clean()
    todo = [n for n in accel.MODULES if args.force or not accel.up_to_date(n)]
    if not todo:
        print(f"compile: all {len(accel.MODULES)} modules up to date")
        return 0
    try:
        from Cython.Build import cythonize
        from setuptools import Extension, setup
    except ImportError as exc:
        print(f"compile: skipped ({exc.name} is not installed): rigd runs as plain Python",
              file=sys.stderr)
        return 0
    exts = [Extension(n, [str(accel.source(n).relative_to(ROOT))]) for n in todo]
    os.chdir(ROOT)
    setup(name="rigd-tick", package_dir=accel.PACKAGE_DIRS, ext_modules=cythonize(
              exts, build_dir="build/cython", quiet=True, nthreads=os.cpu_count() or 1,
              include_path=[str(pxd_tree())],
              compiler_directives={"language_level": 3}),
          script_args=["-q", "build_ext", "--inplace", "--build-temp", "build/temp",
                       "-j", str(os.cpu_count() or 1)])
    print(f"compile: built {len(todo)} of {len(accel.MODULES)} modules")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

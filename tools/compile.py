"""Compile the tick's modules (rigd.accel.MODULES) with Cython, in place, beside their sources.

    .venv/bin/python tools/compile.py [--force] [--clean]

Optional: without Cython or a C compiler rigd runs the same code as plain Python, slower. Only
modules whose source is newer than their extension, or whose extension no build noted compiled
from the sources as they are now, are rebuilt. Generated C goes to build/, and the note of what
each extension was compiled from to build/stamps (rigd/accel.py record(); the package's build
copies an extension so noted instead of compiling it again: setup.py).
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force", action="store_true", help="rebuild every module")
    ap.add_argument("--clean", action="store_true", help="remove the extensions and stop")
    args = ap.parse_args(argv)
    if args.clean:
        return clean()
    build = ROOT / "build"
    inputs = {n: accel.digest(n) for n in accel.MODULES}  # the sources as Cython reads them next
    # stale by mtime, or not noted as compiled from the sources as they are (an mtime can lie)
    todo = [n for n in accel.MODULES if args.force or not accel.up_to_date(n)
            or accel.prebuilt(n, inputs[n], build) is None]
    if not todo:
        print(f"compile: all {len(accel.MODULES)} modules up to date")
        return 0
    try:
        from setuptools import setup

        exts = accel.largest_first(accel.extensions(todo, build))
    except ImportError as exc:
        print(f"compile: skipped ({exc.name} is not installed): rigd runs as plain Python",
              file=sys.stderr)
        return 0
    os.chdir(ROOT)
    setup(name="rigd-tick", package_dir=accel.PACKAGE_DIRS, ext_modules=exts,
          script_args=["-q", "build_ext", "--inplace", "--force", "--build-temp", "build/temp",
                       "-j", str(os.cpu_count() or 1)])  # --force: each of them, whatever the mtimes
    for name in todo:
        accel.record(name, accel.extension(name), inputs[name], build)
    print(f"compile: built {len(todo)} of {len(accel.MODULES)} modules")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

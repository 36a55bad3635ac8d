"""Another revision beside this checkout: the one machinery of every case that compares (base,
laws, tick).

The baseline is the checkout at REV (default: the merge base of HEAD and main), unpacked with
`git archive` into $TMPDIR/rigd-base-<commit> and its tick compiled there with its own
tools/compile.py, once per commit. Either tree runs in a fresh interpreter of this .venv with
the tree first on sys.path (PYTHONPATH, which Python's path finder consults before the editable
install of this checkout), so both sides run on the same Python and libraries. The sides
alternate which goes first from round to round, so a change in the machine's load falls on both.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks import ROOT


def parser(doc: str) -> argparse.ArgumentParser:
    """A comparing case's options: its description (doc's first paragraph) and --base."""
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--base", metavar="REV", help="baseline revision (default: the merge base "
                    "with main)")
    return ap


def git(*args: str) -> str:
    """A git command in this checkout: its output, stripped."""
    return subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True,
                          text=True).stdout.strip()


def default_rev(rev: str | None) -> str:
    """rev, or the merge base of HEAD and main when none is given."""
    return rev or git("merge-base", "HEAD", "main")


def this() -> str:
    """This checkout's short commit, with a + when it has uncommitted changes."""
    return git("rev-parse", "--short", "HEAD") + ("+" if git("status", "--porcelain") else "")


def baseline(rev: str) -> Path:
    """The checkout at rev, unpacked and compiled once per commit: built in a folder of its
    own and renamed into place whole, so a run beside (another checkout's benchmark) finds
    either no tree or a finished one."""
    sha = git("rev-parse", rev)
    tree = Path(tempfile.gettempdir()) / f"rigd-base-{sha[:12]}"
    if (tree / ".compiled").exists():
        return tree
    work = Path(tempfile.mkdtemp(prefix=f"{tree.name}-", dir=tree.parent))
    try:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", sha], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(work)], input=archive, check=True)
        link = work / "rigd" / "drivers"  # pyproject maps drivers/ to rigd.drivers
        if not link.exists():
            link.symlink_to("../drivers")
        p = subprocess.run([sys.executable, "tools/compile.py"], cwd=work, capture_output=True,
                           text=True)
        if p.returncode != 0:
            raise SystemExit(f"benchmarks: {sha[:12]}'s tools/compile.py failed: "
                             f"{p.stderr.strip()[-600:]}")
        (work / ".compiled").write_text(sha)
        os.rename(work, tree)  # atomic; refused when another run's tree got there first
    except OSError:
        if not (tree / ".compiled").exists():
            raise SystemExit(f"benchmarks: {tree} is there without a finished build (a run "
                             f"that stopped half-way?): remove it and run again") from None
    finally:
        if work.exists():
            shutil.rmtree(work)
    return tree


def trees(rev: str | None) -> dict[str, Path]:
    """{"base": the baseline's tree, "this": this checkout}."""
    return {"base": baseline(default_rev(rev)), "this": ROOT}


def env(tree: Path, pure: bool = False, **extra: str) -> dict[str, str]:
    """The environment of a process that runs `tree`'s rigd: the tree first on sys.path, its
    tick compiled, or its source (pure: RIGD_PURE=1)."""
    return {**os.environ, "PYTHONPATH": str(tree), "RIGD_PURE": "1" if pure else "0", **extra}


def run(tree: Path, *args: str, pure: bool = False) -> str:
    """Python in a fresh interpreter in `tree` (env()): its stdout; exits on a failure or on
    a build older than its source."""
    p = subprocess.run([sys.executable, *args], cwd=tree, env=env(tree, pure),
                       capture_output=True, text=True)
    if p.returncode != 0 or "older than" in p.stderr:
        raise SystemExit(f"benchmarks: {tree}: {p.stderr.strip()[-600:]}")
    return p.stdout


def order(r: int, names: tuple[str, ...] = ("base", "this")) -> tuple[str, ...]:
    """The sides of round r, in the order they run: alternating which goes first."""
    return names if r % 2 == 0 else names[::-1]

"""The package layout: drivers/ imports as rigd.drivers, pyproject lists every package."""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_pyproject_lists_every_package():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    dirs = cfg["package-dir"]
    found = set()
    for init in [*ROOT.glob("rigd/**/__init__.py"), *ROOT.glob("drivers/**/__init__.py")]:
        parts = init.parent.relative_to(ROOT).parts
        found.add(".".join(("rigd", *parts)) if parts[0] == "drivers" else ".".join(parts))
    assert set(cfg["packages"]) == found
    assert dirs == {"rigd.drivers": "drivers"}


def test_no_top_level_drivers_import():
    """Nothing imports `drivers` as a top-level name: it is rigd.drivers everywhere."""
    import re

    pat = re.compile(r"^\s*(from|import)\s+drivers\b", re.M)
    offenders = [str(p.relative_to(ROOT)) for d in ("rigd", "drivers", "tests", "tools")
                 for p in (ROOT / d).rglob("*.py") if pat.search(p.read_text())]
    assert offenders == []


def test_one_error_tree():
    """Every exception class rigd and its drivers define is a RigdError (carrying its exit
    code) or one of the RigdInterrupts a signal or the watchdog raise into the control thread."""
    import ast
    import importlib

    from rigd.errors import RigdError, RigdInterrupt

    found = []
    for p in [*(ROOT / "rigd").rglob("*.py"), *(ROOT / "drivers").rglob("*.py")]:
        classes = [n.name for n in ast.walk(ast.parse(p.read_text())) if
                   isinstance(n, ast.ClassDef) and n.bases and n.col_offset == 0]
        if not classes:
            continue
        rel = p.relative_to(ROOT).with_suffix("").parts
        rel = ("rigd", *rel) if rel[0] == "drivers" else rel
        mod = importlib.import_module(".".join(rel).removesuffix(".__init__"))
        for name in classes:
            cls = getattr(mod, name, None)
            if isinstance(cls, type) and issubclass(cls, BaseException):
                found.append(cls)
                assert issubclass(cls, (RigdError, RigdInterrupt)), f"{p}: {name}"
                assert issubclass(cls, Exception) or issubclass(cls, RigdInterrupt), name
    assert len(found) >= 30  # the walk found the tree (sinks, API, files, drivers, studies)
    assert {c.__name__ for c in found if issubclass(c, RigdInterrupt)} == {
        "RigdInterrupt", "ForcedStop", "LinkHung", "StartupStop"}

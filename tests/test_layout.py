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

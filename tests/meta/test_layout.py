"""The package layout: drivers/ imports as rigd.drivers, pyproject lists every package, the
root of rigd/ stays small (the tick is rigd.runtime)."""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_pyproject_lists_every_package():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    dirs = cfg["package-dir"]
    found = set()
    for init in [*ROOT.glob("rigd/**/__init__.py"), *ROOT.glob("drivers/**/__init__.py")]:
        parts = init.parent.relative_to(ROOT).parts
        found.add(".".join(("rigd", *parts)) if parts[0] == "drivers" else ".".join(parts))
    assert set(cfg["packages"]) == found
    assert dirs == {"rigd.drivers": "drivers"}


def test_root_holds_at_most_ten_modules():
    """rigd/'s root holds at most 10 modules (the rest live in packages named for their jobs),
    and the tick's parts live in rigd/runtime/, not beside it: no module, no stale extension."""
    root = ROOT / "rigd"
    modules = sorted(p.name for p in root.glob("*.py"))
    assert len(modules) <= 10, modules
    tick = ("loop", "clock", "timing", "record", "rt", "boundary", "events", "stop")
    assert all((root / "runtime" / f"{m}.py").is_file() for m in tick)
    assert [p.name for p in root.iterdir() if p.stem.split(".")[0] in tick] == []


def test_nothing_reaches_into_the_loop():
    """The Loop is built whole by its constructor (rigd.runtime.parts): no module sets one of
    its attributes afterwards or reads a private one."""
    import re

    sets = re.compile(r"^\s*[\w.]*\bloop\.\w+\s*=[^=]", re.M)
    private = re.compile(r"\bloop\._\w")
    own = ROOT / "rigd" / "runtime" / "loop.py"
    found = [f"{p.relative_to(ROOT)}: {m.group().strip()}"
             for d in ("rigd", "drivers", "tests", "tools", "benchmarks")
             for p in (ROOT / d).rglob("*.py")
             if p != own for pat in (sets, private) for m in pat.finditer(p.read_text())]
    assert found == []


def test_no_top_level_drivers_import():
    """Nothing imports `drivers` as a top-level name: it is rigd.drivers everywhere."""
    import re

    pat = re.compile(r"^\s*(from|import)\s+drivers\b", re.M)
    offenders = [str(p.relative_to(ROOT)) for d in ("rigd", "drivers", "tests", "tools",
                                                    "benchmarks")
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


def _imports() -> dict[str, set[str]]:
    """Module -> the rigd modules it imports, at module level or inside functions (what a
    `TYPE_CHECKING` block imports aside), each import also of the packages above its target
    (Python runs their __init__ first)."""
    import ast

    mods = {}
    for base, pkg in ((ROOT / "rigd", "rigd"), (ROOT / "drivers", "rigd.drivers")):
        for p in base.rglob("*.py"):
            mods[".".join((pkg, *p.relative_to(base).with_suffix("").parts))
                 .removesuffix(".__init__")] = p

    def known(name: str) -> str:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name

    graph = {}
    for m, p in mods.items():
        tree = ast.parse(p.read_text())
        typing_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                       and getattr(node.test, "id", "") == "TYPE_CHECKING"
                       for n in ast.walk(node)}
        here = m.split(".") if p.name == "__init__.py" else m.split(".")[:-1]
        deps = set()
        for node in ast.walk(tree):
            if id(node) in typing_only or not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                base = (".".join(here[:len(here) - node.level + 1] + [node.module or ""])
                        .rstrip(".") if node.level else node.module or "")
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base
                           for a in node.names]
            for t in map(known, targets):
                while t and t != m and not m.startswith(t + "."):
                    deps.add(t)
                    t = t.rpartition(".")[0]
        graph[m] = deps
    return graph


def test_no_import_cycles():
    """No two rigd modules import each other, directly or around a loop, counting imports
    inside functions: the layers stand in one order (a cycle is listed whole)."""
    graph = _imports()
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while not comp or comp[-1] != v:
                comp.append(stack.pop())
                on.discard(comp[-1])
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert len(graph) > 120 and any("rigd.logs.run" in d for d in graph.values())
    assert cycles == []


def test_no_test_loads_code_by_path():
    """Tests import what they share (tests/support/, the fakes) as modules: none executes a
    file by its path or edits sys.path to reach one."""
    import re

    pat = re.compile(r"spec_from_file_location|SourceFileLoader|sys\.path\.(insert|append)")
    found = [str(p.relative_to(ROOT)) for p in (ROOT / "tests").rglob("*.py")
             if p != Path(__file__).resolve() and pat.search(p.read_text())]
    assert found == []


def test_tests_mirror_the_packages():
    """A test lives in the folder of the package it tests (tests/control/ for rigd/control/ ...;
    tests/meta/ for the layout and the docs, tests/chaos/ for the hostile-input suites), the
    helpers they share in tests/support/; a test imports no other test module."""
    import re

    tests = ROOT / "tests"
    assert sorted(p.name for p in tests.glob("*.py")) == ["conftest.py"]
    rigd_parts = {p.name for p in (ROOT / "rigd").iterdir() if (p / "__init__.py").exists()}
    own = {"meta", "chaos", "support", "data", "drivers", "runtime"}
    folders = {p.name for p in tests.iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert folders - rigd_parts - own == set(), "a test folder that mirrors no package"
    cross = re.compile(r"^\s*(from|import)\s+test_\w+", re.M)
    assert [str(p.relative_to(ROOT)) for p in tests.rglob("test_*.py")
            if cross.search(p.read_text())] == []


def test_benchmarks_are_one_runner():
    """The benchmarks are cases of `python -m benchmarks` (benchmarks/cases/, one module each,
    every one named in benchmarks.CASES and nothing else), run as modules from the checkout's
    root: no benchmark script is left in tools/, and no benchmark edits sys.path or loads
    code by its path."""
    import re

    from benchmarks import CASES

    assert sorted(p.name for p in (ROOT / "tools").glob("bench*.py")) == []
    modules = {f"benchmarks.cases.{p.stem}" for p in (ROOT / "benchmarks" / "cases").glob("*.py")
               if p.stem != "__init__"}
    assert set(CASES.values()) == modules and len(CASES) == len(modules)
    pat = re.compile(r"spec_from_file_location|SourceFileLoader|sys\.path\.(insert|append)|"
                     r"sys\.path\s*=")
    found = [str(p.relative_to(ROOT)) for p in (ROOT / "benchmarks").rglob("*.py")
             if pat.search(p.read_text())]
    assert found == []

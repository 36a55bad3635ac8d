"""Where the suite's CPU goes (RIGD_TEST_CPU=DIR): per test module, the CPU seconds of the
pytest process itself plus those of the children it waited for (getrusage SELF and CHILDREN
deltas around each test, its fixtures' set-up and tear-down included), and the processes each
module started, by command. Each pytest process (the controller, every xdist worker) writes
DIR/<pid>.json after each module and when it ends; `python tools/test_cpu.py DIR` prints the
table."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import pytest


def _cpu() -> tuple[float, float]:
    s = resource.getrusage(resource.RUSAGE_SELF)
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime, c.ru_utime + c.ru_stime


def command(args) -> str:
    """A process's kind: `rigd <command>`, `python -m <module>`, `python -c`, or the program."""
    argv = [args] if isinstance(args, (str, bytes, os.PathLike)) else list(args)
    argv = [os.fsdecode(a) for a in argv]
    if not argv:
        return "?"
    prog = os.path.basename(argv[0].split()[0])
    rest = argv[1:]
    if prog.startswith("python") or argv[0] == sys.executable:
        if rest[:1] == ["-m"] and len(rest) > 1:
            prog, rest = f"-m {rest[1]}", rest[2:]
        elif rest[:1] == ["-c"]:
            return "python -c"
        else:
            return f"python {os.path.basename(rest[0]) if rest else ''}".strip()
    if prog in ("rigd", "-m rigd"):
        sub = next((a for a in rest if not a.startswith("-")), "")
        # rigd's own commands are words; a bare `rigd --config x` is the daemon
        return f"rigd {sub}" if sub.isidentifier() else "rigd (daemon)"
    return prog


class CpuProfile:
    """The plugin: one per pytest process."""

    def __init__(self, out: Path):
        self.out = out
        self.cpu: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0])  # self, kids, wall
        self.procs: dict[str, Counter] = defaultdict(Counter)
        self.module = "(collection)"
        self.start = _cpu()
        self.t0 = time.monotonic()
        self._wrap_popen()

    def _wrap_popen(self) -> None:
        real = subprocess.Popen.__init__
        plugin = self

        def init(popen, args, *a, **kw):
            plugin.procs[plugin.module][command(args)] += 1
            real(popen, args, *a, **kw)

        subprocess.Popen.__init__ = init

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        self.module = item.nodeid.split("::")[0]
        s0, c0 = _cpu()
        t0 = time.monotonic()
        yield
        s1, c1 = _cpu()
        row = self.cpu[self.module]
        row[0] += s1 - s0
        row[1] += c1 - c0
        row[2] += time.monotonic() - t0
        if nextitem is None or nextitem.path != item.path:  # a module done: a stopped run
            self._write(item.config)  # still leaves the figures of those it finished

    def pytest_sessionfinish(self, session):
        self._write(session.config)

    def _write(self, config) -> None:
        s, c = _cpu()
        total = {"self": s, "children": c, "wall": time.monotonic() - self.t0}
        self.out.mkdir(parents=True, exist_ok=True)
        tmp = self.out / f"{os.getpid()}.json.part"
        tmp.write_text(json.dumps({
            "worker": getattr(config, "workerinput", {}).get("workerid", "main"),
            "total": total, "modules": self.cpu,
            "procs": {m: dict(c) for m, c in self.procs.items()}}))
        tmp.replace(self.out / f"{os.getpid()}.json")


def register(config) -> None:
    """Turn the profile on when RIGD_TEST_CPU names a directory."""
    out = os.environ.get("RIGD_TEST_CPU")
    if out:
        config.pluginmanager.register(CpuProfile(Path(out)), "rigd_cpu_profile")

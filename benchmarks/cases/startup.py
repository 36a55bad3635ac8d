"""CPU seconds a rigd process costs from exec to exit, per command the test suite starts, side
by side with a baseline revision in one run.

    .venv/bin/python -m benchmarks startup [--base REV] [--rounds 7] [--only NAME ...]

The suite starts about 2,000 real rigd processes (the daemon, `rigd check`, replay, export,
ctl, emulate, the API gateway, the study's workers), so every 100 ms of start-up is minutes of
CI. Each command runs in a fresh interpreter of this .venv, once per tree per round, the trees
alternating which goes first (benchmarks/trees.py); the figure is the process's user + system
CPU from os.wait4, which counts the children it waited for (the MCAP writer process of a
logged run), as the median and the best over the rounds; the ratio is this / base of each.
Bytecode is written and one untimed run per command and tree goes first, so start-up is
measured as CI pays it after its first run. Every command must exit as its row says on both
trees (a command that fails fast would look cheap).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.trees import default_rev, env, git, order, parser, this
from benchmarks.trees import trees as side_by_side

# name -> (argv after the interpreter, the exit code it must give); {log} is the tree's log of
# its last logged run, {dir} a directory of the tree's own, {root} the tree, {port} a free one
COMMANDS: dict[str, tuple[list[str], int]] = {
    "rigd --help": (["-m", "rigd", "--help"], 0),
    "rigd check": (["-m", "rigd", "check"], 0),
    "rigd run 1 s, logged": (["-m", "rigd", "--set", "rig.duration_s=1", "--log", "{log}"], 0),
    "rigd run 1 s, --no-log": (["-m", "rigd", "--set", "rig.duration_s=1", "--no-log"], 0),
    "rigd replay": (["-m", "rigd", "replay", "{log}"], 0),
    "rigd export --to csv": (["-m", "rigd", "export", "{log}", "--to", "csv", "-o",
                              "{dir}/out.csv", "--force"], 0),
    "rigd runs": (["-m", "rigd", "runs", "{dir}"], 0),
    "rigd ctl status (no daemon)": (["-m", "rigd", "ctl", "status", "--socket",
                                     "{dir}/none.sock"], 3),
    "api gateway (no settings)": (["-m", "rigd.api.gateway_main", "{dir}/none.sock"], 3),
    "rigd emulate 0.3 s (modbus)": (["-m", "rigd", "emulate", "--config", "{root}/config/lab.toml",
                                     "--set", "driver.host=127.0.0.1", "--set",
                                     "driver.port={port}", "--duration", "0.3"], 0),
    "import config + run (study worker)": (["-c", "import rigd.config.loader, rigd.run"], 0),
}


def free_port() -> int:
    """A loopback TCP port nobody listens on now (the emulator's)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cpu_s(argv: list[str], cwd: Path, environ: dict[str, str], want: int, name: str) -> float:
    """One run of the interpreter with argv: its CPU seconds (user + system, its waited-for
    children included); exits when it does not exit with `want`."""
    p = subprocess.Popen([sys.executable, *argv], cwd=cwd, env=environ, stdin=subprocess.DEVNULL,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = p.stderr.read() if p.stderr else b""
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = code = os.waitstatus_to_exitcode(status)
    if code != want:
        raise SystemExit(f"benchmarks: {name!r} in {environ['PYTHONPATH']} exited {code}, not "
                         f"{want}: {err.decode(errors='replace').strip()[-600:]}")
    return ru.ru_utime + ru.ru_stime


def main(argv: list[str] | None = None) -> int:
    ap = parser(__doc__)
    ap.add_argument("--rounds", type=int, default=7, help="timed runs of each command per tree")
    ap.add_argument("--only", nargs="+", metavar="NAME", choices=list(COMMANDS),
                    help="these commands alone (default: all)")
    a = ap.parse_args(argv)
    names = a.only or list(COMMANDS)
    sides = side_by_side(a.base)
    environ = {}
    for side, tree in sides.items():
        e = env(tree)
        e.pop("PYTHONDONTWRITEBYTECODE", None)  # start-up as CI pays it: bytecode cached
        environ[side] = e
    times: dict[str, dict[str, list[float]]] = {n: {s: [] for s in sides} for n in names}
    with tempfile.TemporaryDirectory(prefix="rigd-startup-") as tmp:
        dirs = {s: Path(tmp, s) for s in sides}
        for d in dirs.values():
            d.mkdir()
        logs = {s: 0 for s in sides}

        def one(side: str, name: str) -> float:
            args, want = COMMANDS[name]
            if "{log}" in args and name.startswith("rigd run"):
                logs[side] += 1  # a logged run refuses an existing file: a new name each time
            fill = {"log": str(dirs[side] / f"run-{logs[side]}.mcap"), "dir": str(dirs[side]),
                    "root": str(sides[side]), "port": str(free_port())}
            return cpu_s([x.format(**fill) for x in args], dirs[side], environ[side], want, name)

        for side in sides:  # bytecode written, the log there: untimed
            one(side, "rigd run 1 s, logged")
            for name in names:
                one(side, name)
        for r in range(a.rounds):
            for name in names:
                for side in order(r, tuple(sides)):
                    times[name][side].append(one(side, name))
    load = os.getloadavg()[0]
    base = git("rev-parse", "--short", default_rev(a.base))
    print(f"CPU s per process, this {this()} vs base {base} ({a.rounds} rounds, load average "
          f"{load:.1f})\n")
    print("| command | base median | base best | this median | this best | median ratio | "
          "best ratio |")
    print("|---|---|---|---|---|---|---|")
    total = {s: 0.0 for s in sides}
    for name in names:
        med = {s: statistics.median(times[name][s]) for s in sides}
        best = {s: min(times[name][s]) for s in sides}
        for s in sides:
            total[s] += med[s]
        print(f"| {name} | {med['base']:.3f} | {best['base']:.3f} | {med['this']:.3f} | "
              f"{best['this']:.3f} | {med['this'] / med['base']:.2f} | "
              f"{best['this'] / best['base']:.2f} |")
    print(f"| all of them, medians summed | {total['base']:.3f} | | {total['this']:.3f} | | "
          f"{total['this'] / total['base']:.2f} | |")
    return 0

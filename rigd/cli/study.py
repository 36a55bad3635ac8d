"""CLI of studies: `rigd study` (a grid and random plants through the daemon's own loop, on
local processes or a Dask cluster) and `rigd tune` (a law's gains by optuna). The commands
import their modules lazily (dask, pyarrow and optuna are the `study` extra)."""

from __future__ import annotations

import argparse


def _exec_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", "-c", required=True, metavar="STUDY.toml",
                   help="the study file (docs/studies.md)")
    p.add_argument("--out", metavar="DIR", help="results directory (default: studies/<name>)")
    p.add_argument("--jobs", "-j", type=int, metavar="N",
                   help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask distributed cluster instead of local processes")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def register(sub) -> None:
    s = sub.add_parser("study", help="run a study: controllers x grid x random plants, "
                       "summaries to a table, a report and plots; resumes where it stopped")
    _exec_args(s)
    s.add_argument("--fresh", action="store_true",
                   help="discard the results already in --out and start over")
    s.set_defaults(func=_cmd("rigd.study.runner"))
    t = sub.add_parser("tune", help="optimise a law's gains with optuna (seeded TPE) on a "
                       "study's plants; a [controller] TOML snippet of the best")
    _exec_args(t)
    t.add_argument("--controller", required=True, metavar="KIND", help="the law to tune")
    t.add_argument("--trials", type=int, metavar="N", help="override [tune] trials")
    t.set_defaults(func=_cmd("rigd.study.tune"))


def _cmd(module: str):
    def run(args: argparse.Namespace) -> int:
        import importlib
        import sys

        try:
            mod = importlib.import_module(module)
        except ImportError as exc:
            print(f"rigd {args.command}: {exc.name} is not installed: pip install "
                  f"'rigd[study]'", file=sys.stderr)
            return 2
        return mod.main(args)
    return run

"""CLI of logging and viewing: run's --log/--no-log/--rerun, and `replay`, `compare`,
`recover`, `identify`. Command bodies import their modules lazily, so `rigd --help` stays instant."""

from __future__ import annotations

import argparse
from typing import Any

from ..sinks.rerun_mode import MODES
from . import SetAction

RERUN_HELP = f"Rerun viewer stream: {MODES} (serve binds 127.0.0.1; see [rerun])"


def add_run_args(p: argparse.ArgumentParser) -> None:
    """--log PATH / --no-log / --rerun MODE on `rigd run` (override [log] and [rerun])."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--log", metavar="PATH", help="MCAP log file (default: [log] path, else "
                   "runs/<UTC timestamp>-<controller>.mcap)")
    g.add_argument("--no-log", action="store_true", help="do not write an MCAP log")
    p.add_argument("--rerun", metavar="MODE", help=RERUN_HELP)
    p.add_argument("--note", metavar="TEXT", help="a note on this run, stored in its log "
                   "(run.note; [run] holds operator, rig, purpose, tags)")


def run_overrides(args: argparse.Namespace) -> list[Any]:
    """The run's logging flags as config overrides (rigd.config.loader.Override), validated
    like the file; --rerun MODE is checked here for its own wording."""
    from ..config import ConfigError
    from ..config.loader import Override
    from ..sinks.rerun_mode import parse

    out = []
    if getattr(args, "log", None):
        out += [Override(f"--log {args.log}", ("log", "enabled"), True),
                Override(f"--log {args.log}", ("log", "path"), args.log)]
    if getattr(args, "no_log", False):
        out.append(Override("--no-log", ("log", "enabled"), False))
    if getattr(args, "rerun", None):
        try:
            parse(args.rerun)
        except ValueError as exc:
            raise ConfigError(f"--rerun: {exc}") from None
        out.append(Override(f"--rerun {args.rerun}", ("rerun", "mode"), args.rerun))
    if getattr(args, "note", None) is not None:
        out.append(Override("--note", ("run", "note"), args.note))
    return out


def register(sub) -> None:
    r = sub.add_parser("replay", help="recompute the summary of MCAP logs; export, plot, view")
    r.add_argument("logs", nargs="+", metavar="LOG", help="MCAP log files, or a split log's "
                   "directory; the parts of one split run are joined into that run")
    r.add_argument("--json", action="store_true", help="the summary as JSON on stdout (the "
                   "run's keys; a list for several logs)")
    r.add_argument("--window", nargs=2, type=float, metavar=("T0", "T1"),
                   help="the metrics over rig time T0-T1 s alone, as if the run began at T0 "
                        "(ss_eRMS over the whole window)")
    r.add_argument("--csv", metavar="OUT.csv", help="every sample of one log as CSV")
    r.add_argument("--plot", metavar="OUT.png|.svg|.pdf", help="levels vs references, "
                   "pumps, dhat (the paper's figure layout; several logs are overlaid), with "
                   "commands, marks, mode changes and trips marked, the metrics window shaded")
    r.add_argument("--rerun", metavar="MODE", help=RERUN_HELP)
    cf = r.add_argument_group("counterfactual (--as KIND): another law on the logged run's "
                              "plant and disturbance")
    cf.add_argument("--as", dest="as_kind", metavar="KIND",
                    help="run law KIND against the plant identified from the log and the "
                         "disturbance reconstructed from it; both runs side by side")
    cf.add_argument("--plant", choices=("identified", "model"), default="identified",
                    help="identified: k1..k4 by the Section 6.1 estimator (default); model: "
                         "the log's [model]")
    cf.add_argument("--disturbance", choices=("residual", "dhat"), default="residual",
                    help="residual: y minus the plant under the logged u (default); dhat: the "
                         "logged DO estimate (takes the log's [model])")
    cf.add_argument("--fit-window", nargs=2, type=float, metavar=("T0", "T1"),
                    help="identify over T0-T1 s of rig time (default: before the simulated "
                         "coupling valve opens, else the whole log)")
    cf.add_argument("--set", dest="sets", action=SetAction, default=[], metavar="KEY=VALUE",
                    help="override the counterfactual run's config (its gains: "
                         "--set controller.asmc.C=0.2)")
    r.set_defaults(func=_replay)
    register_export(sub)
    cp = sub.add_parser("compare", help="runs side by side over one common window: every "
                        "metric, the differences, warnings where they differ, an overlaid plot")
    cp.add_argument("logs", nargs="+", metavar="LOG", help="two or more MCAP logs (files, "
                    "split runs' directories or the names given to --log); the first is the "
                    "one the others are compared against")
    cp.add_argument("--window", nargs=2, type=float, metavar=("T0", "T1"),
                    help="compare over T0-T1 s (with --align: relative to the moment); "
                         "default: the span every run covers (with --align: from the moment "
                         "to the shortest run's end)")
    cp.add_argument("--align", metavar="MOMENT", help="shift each run so MOMENT is t = 0: "
                    "valve (the simulated coupling opening), mark:TEXT, cmd:METHOD, or an "
                    "event code")
    cp.add_argument("--json", action="store_true", help="the comparison as JSON on stdout "
                    "(runs, their windows, metrics, differences, warnings)")
    cp.add_argument("--plot", metavar="OUT.png|.svg|.pdf", help="the runs overlaid on the "
                    "aligned time axis, the window shaded (format from the suffix)")
    cp.set_defaults(func=_cmd("logs.compare"))
    _register_runs(sub)
    c = sub.add_parser("recover", help="write a valid, indexed copy of a truncated MCAP log")
    c.add_argument("log", metavar="BAD.mcap")
    c.add_argument("-o", "--output", required=True, metavar="GOOD.mcap")
    c.set_defaults(func=_cmd("logs.recover"))
    i = sub.add_parser("identify", help="estimate k1..k4 from a log: the Section 6.1 "
                       "estimator (68)-(70), cross-checked by least squares")
    i.add_argument("log", metavar="LOG", help="an MCAP log, or a split log's directory")
    i.add_argument("--a", type=float, default=None, help="estimator pole a < 0 of (70) "
                   "(default -2)")
    i.add_argument("--p", type=float, default=None, help="estimator adaptation gain p > 0 of "
                   "(70) (default 0.5)")
    i.add_argument("--json", action="store_true", help="results as JSON on stdout")
    i.set_defaults(func=_cmd("logs.identify"))


def _replay(args: argparse.Namespace) -> int:
    """`rigd replay`, or with --as KIND its counterfactual (rigd.logs.counterfactual)."""
    return _cmd("logs.counterfactual" if args.as_kind else "logs.replay")(args)


def register_export(sub) -> None:
    """`rigd export LOG --to mat|parquet|csv` (rigd.logs.export; the names are its FORMATS)."""
    e = sub.add_parser("export", help="a log as MATLAB .mat, Parquet or CSV (samples, events, "
                       "commands, marks, units, config)")
    e.add_argument("log", metavar="LOG", help="an MCAP log, a split run's directory, or the "
                   "name given to --log")
    e.add_argument("--to", required=True, choices=("mat", "parquet", "csv"),
                   help="mat: a struct per signal group (MATLAB, scipy); parquet: one table, "
                        "the events in its metadata (pyarrow); csv: the samples, and the "
                        "events in X-events.csv")
    e.add_argument("-o", "--output", metavar="OUT", help="the file to write, or a directory "
                   "to write it into (default: beside the log, X.mcap -> X.mat)")
    e.add_argument("--force", action="store_true", help="replace an existing output file")
    e.set_defaults(func=_cmd("logs.export"))
def _register_runs(sub) -> None:
    """`rigd runs`: the runs of a log directory (rigd.logs.index)."""
    r = sub.add_parser("runs", help="list the runs in a log directory: start, metadata, law, "
                       "duration, ending, metrics")
    r.add_argument("dir", nargs="?", metavar="DIR", help="the log directory (default: [log] "
                   "dir's default, $RIGD_LOG_DIR or runs/)")
    r.add_argument("--json", action="store_true", help="a JSON list, one object a run")
    r.add_argument("--sort", default="start", choices=("start", "name", "duration", "ticks",
                   "law", "ending", "operator", "erms1", "erms2", "unorm1", "unorm2"),
                   help="order of the runs (default: start); unreadable logs come last")
    r.add_argument("--reverse", action="store_true", help="the other way round")
    r.add_argument("--law", metavar="KIND", help="only runs in which law KIND closed the loop")
    r.add_argument("--tag", metavar="TAG", help="only runs whose [run] tags hold TAG")
    r.add_argument("--since", metavar="ISO-DATE", help="only runs started at or after this "
                   "(UTC unless it says otherwise)")
    r.add_argument("--ending", choices=("completed", "stopped", "fault", "driver", "safety",
                                        "internal", "cut"),
                   help="only runs that ended so (fault: driver, safety or internal; cut: a "
                        "log never closed)")
    r.set_defaults(func=_cmd("logs.index"))


def _cmd(name: str):
    def run(args: argparse.Namespace) -> int:
        import importlib

        return importlib.import_module(f"rigd.{name}").main(args)
    return run

"""rigd's command line. Heavy modules are imported inside the commands, so --help is instant."""

from __future__ import annotations

import argparse
import sys
from functools import cache

from ..errors import EXIT_ERROR, EXIT_OK, EXIT_USAGE, RigdError

# Subcommands: name -> module with register(subparsers). Each module keeps its heavy imports
# inside its command function, so building the parser (and --help) stays instant.
COMMAND_MODULES = {
    "run": "rigd.cli",
    "check": "rigd.cli",
    "replay": "rigd.cli.logs",
    "export": "rigd.cli.logs",
    "compare": "rigd.cli.logs",
    "runs": "rigd.cli.logs",
    "recover": "rigd.cli.logs",
    "identify": "rigd.cli.logs",
    "emulate": "rigd.cli.emulate",
    "calibrate": "rigd.cli.calibrate",
    "ctl": "rigd.cli.ctl",
    "study": "rigd.cli.study",
    "tune": "rigd.cli.study",
}


UNSUPERVISED_FLAG = "--allow-unsupervised-hardware"


class SetAction(argparse._AppendAction):
    """`--set KEY=VALUE`, repeatable. argparse strips a value of `--` (`--set=--`) to an
    empty list; it is kept as the text given, which the config refuses as it refuses any
    assignment without KEY=."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        super().__call__(parser, namespace, values if isinstance(values, str) else "--",
                         option_string)


def _config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", "-c", metavar="FILE",
                   help="TOML config (default: the embedded default, the paper's real-time "
                        "scenario on the simulated rig)")
    p.add_argument("--set", dest="sets", action=SetAction, default=[], metavar="KEY=VALUE",
                   help="override a config value, validated like the file (repeatable), "
                        "e.g. --set controller.kind=asmc --set loop.rate_hz=1000 "
                        "--set driver.levels[0].gain=0.01")
    p.add_argument(UNSUPERVISED_FLAG, dest="unsupervised", action="store_true",
                   help="let safety.enabled = false run with a hardware driver: nothing then "
                        "stands between the law and the pumps (never needed with the sim)")


def parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command line; given a command, with its module's subcommands alone (the others'
    modules, ctl's client among them, cost a run ~30 ms to import and register), which parse
    that command's arguments as the whole parser does. Any word that is no command gets the
    whole parser (which says so), one for all such words."""
    return _parser(COMMAND_MODULES.get(command))


@cache  # built once per process and module: main() may be called many times (tools, tests)
def _parser(module: str | None) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rigd", allow_abbrev=False, description="Real-time controller daemon for the Feedback 33-230 "
        "coupled-tank rig (Gandikota & Das 2019 DO + ABLSMC and baselines). "
        "`rigd --config F` is `rigd run --config F`.")
    from .. import __version__
    p.add_argument("--version", action="version", version=f"rigd {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    import importlib

    modules = [module] if module is not None else COMMAND_MODULES.values()
    for name in dict.fromkeys(modules):
        importlib.import_module(name).register(sub)
    return p


def register(sub) -> None:
    r = sub.add_parser("run", help="run the loop (the default command)", allow_abbrev=False)
    _config_args(r)
    r.add_argument("--duration", metavar="S", help='rig time to run [s], or "forever": until '
                   "a stop command, a signal or a fault (rig.duration_s)")
    r.add_argument("--resume", action="store_true", help="start from the state file ([state]): "
                   "closed loop at once with the learnt adaptive state (docs/service.md)")
    r.add_argument("--json", action="store_true",
                   help="print the run summary as one JSON object on stdout, nothing else")
    r.add_argument("--debug", action="store_true",
                   help="on a fault or an internal error, also print its traceback to stderr")
    from .logs import add_run_args

    add_run_args(r)  # --log PATH, --no-log, --rerun MODE
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("check", help="validate a config and print it resolved",
                       allow_abbrev=False)
    _config_args(c)
    c.set_defaults(func=cmd_check)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or (argv[0].startswith("-") and argv[0] not in ("-h", "--help", "--version")):
        argv.insert(0, "run")  # `rigd --config F` is `rigd run --config F`; a word is a command
    try:
        code = _dispatch(argv)
        sys.stdout.flush()  # here, not at exit, where a reader gone is a message of its own
        return code
    except KeyboardInterrupt:
        return EXIT_OK
    except BrokenPipeError:  # `rigd replay LOG | head -1`: the reader has what it wanted
        from ..console import mute

        mute(sys.stdout)  # the rest, and the flush at exit, to /dev/null
        return EXIT_OK


def _dispatch(argv: list[str]) -> int:
    try:
        args = parser(argv[0]).parse_args(argv)
    except SystemExit as exc:  # argparse: usage errors exit 2, --help exits 0
        return int(exc.code or 0)
    try:
        return args.func(args)
    except RigdError as exc:  # not handled nearer: one line, the kind's exit code
        from ..console import say

        say(f"rigd {argv[0]}: {exc}")
        return exc.exit_code


def _config(args):
    """The config of a command: file, --set, then the command's flags (--duration, --resume,
    --log, ...), all validated as one config before anything is touched (ConfigError). SIGHUP
    reads the config again through this too."""
    from .logs import run_overrides
    from ..config import load
    from ..config.loader import Override

    flags = run_overrides(args)
    d = getattr(args, "duration", None)  # run's is text ("forever"), emulate's a number
    if d is not None:
        value = d
        if isinstance(d, str):
            d = value = d.strip()
            try:
                value = d if d == "forever" else float(d)
            except ValueError:
                pass  # refused by rig.duration_s with its own wording
        flags.append(Override(f"--duration {d}", ("rig", "duration_s"), value))
    if getattr(args, "resume", False):
        flags.append(Override("--resume", ("state", "resume"), True))
    return load(args.config, args.sets, overrides=flags, unsupervised_ok=args.unsupervised)


def _load(args):
    """_config, or None after saying why."""
    from ..config import ConfigError

    try:
        return _config(args)
    except ConfigError as exc:
        print(f"rigd: config error:\n{exc}", file=sys.stderr)
        return None


def cmd_check(args) -> int:
    cfg = _load(args)
    if cfg is None:
        return EXIT_USAGE
    from ..config import dump

    print(dump(cfg), end="")
    print(f"# config OK: {args.config or '(default)'}", file=sys.stderr)
    return EXIT_OK


def cmd_run(args) -> int:
    cfg = _load(args)
    if cfg is None:
        return EXIT_USAGE
    from ..console import say
    from ..run import execute
    from ..summary import render, summarise, to_json

    try:
        _, res = execute(cfg, progress=not args.json or sys.stderr.isatty(),
                         reload=lambda: _config(args))  # SIGHUP reads the same sources
    except Exception as exc:  # last resort: say what happened, exit 1
        say(f"rigd: internal error: {type(exc).__name__}: {exc}")
        if args.debug:
            import traceback

            traceback.print_exception(exc)
        return EXIT_ERROR
    import gc

    gc.freeze()  # the process ends with this command: what is alive is not torn down at exit
    # (the run's objects; the config's models were frozen as they were imported)
    # after a run, a terminal may be gone (its window closed mid-run): rigd.console mutes it
    if args.json:
        say(to_json(summarise(cfg, res)), out=True)
    elif res.started:  # a run that ended in start-up has no figures to show
        say(render(summarise(cfg, res)), out=True)
    if res.exit_code or not res.started:
        say(f"rigd: {res.stop_reason}")
    if args.debug and res.error is not None:
        import traceback

        traceback.print_exception(res.error)
    if res.abandoned:  # a thread stuck in a driver or sink call must not hold the exit
        import os

        say(f"rigd: abandoned on the way out: {', '.join(res.abandoned)}")
        os._exit(res.exit_code)
    return res.exit_code

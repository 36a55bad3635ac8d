"""`rigd replay`: the run summary recomputed from MCAP logs with the run's own code (TankStats,
Histogram, summarise), so a log and its live run agree; CSV, the paper's figure layout, and
the Rerun viewer (columnar) from the same decoded arrays.

Recomputed exactly: every metric, tick counts, lateness/compute/phase figures, events, stop
reason and exit code; phases_us.sink lacks the last tick (a record carries the previous tick's
sink time). What describes the live process is not in the samples: wall_time_s and ticks_per_s
come from the span of the logged wall times; CPU use and real-time settings stay empty.
"""

from __future__ import annotations

import math
from typing import Any

from ..console import say
from ..errors import EXIT_ERROR, EXIT_OK, EXIT_USAGE
from .read import Log, LogError
from .recompute import config_of, summary_of


def comparison(logs: list[Log], sums: list[dict[str, Any]]) -> str:
    """Several logs side by side, per tank ||u||2 / max|u| / ss_eRMS (Tables 3 and 4)."""
    n = max(len(s["tanks"]) for s in sums)
    head = "| log | controller | " + " | ".join(
        f"‖u{i}‖2 | max abs(u{i}) | ss_eRMS{i}" for i in range(1, n + 1)) + " |"
    lines = [head, "|" + "---|" * (2 + 3 * n)]
    for log, s in zip(logs, sums):
        cells = []
        for tk in s["tanks"]:
            cells += [f"{tk['u_norm2']:.4f}", f"{tk['u_max']:.4f}", f"{tk['ss_erms']:.4f}"]
        cells += [""] * (3 * n - len(cells))
        lines.append(f"| {log.path} | {s['controller']} | " + " | ".join(cells) + " |")
    w0, w1 = sums[0]["ss_window_s"]
    lines.append(f"\n‖u‖2 sampled every {sums[0]['norm_sample_s']:g} s; ss_eRMS over "
                 f"{w0:g}-{w1:g} s (each log's own config)")
    return "\n".join(lines)




def to_rerun(log: Log, mode_text: str) -> None:
    """Send a log to the viewer as columns, decimated to the log's [rerun] rate."""
    from ..sinks import rerun as rrs
    from ..sinks.rerun_mode import parse

    cfg = config_of(log)
    mode = parse(mode_text)
    s = log.samples[::rrs.decimation(cfg)]
    server = None
    rec, bp = rrs.new_stream(cfg.rig.tanks, app="rigd-replay")
    if mode.kind == "save":
        rec.save(mode.arg, default_blueprint=bp)
    else:
        if mode.kind == "serve":
            server, url = rrs.start_server(cfg.rerun.bind, int(mode.arg))
        elif mode.kind == "spawn":
            url = rrs.spawn_viewer()
        else:
            url = mode.arg
        if not rrs.probe(url):
            raise LogError(f"--rerun {mode_text}: no Rerun viewer answers at {url}")
        rec.connect_grpc(url, default_blueprint=bp)
    rrs.send_columns(rec, log.layout.names, {n: s[n] for n in log.layout.names}, cfg.rig.tanks)
    rec.flush(timeout_sec=30.0)
    if server is not None:
        say(f"rigd replay: serving {log.path} at {url}; Ctrl-C to stop")
        try:
            server.wait()
        except KeyboardInterrupt:
            pass
        finally:
            server.terminate()
            server.wait()
    rec.disconnect()


def read_or_say(paths: list[str]) -> list[Log] | None:
    """The logs the arguments name (split runs joined), each one's losses said; None after
    saying why they cannot be read."""
    from .parts import read_logs

    try:
        logs = read_logs(paths)
    except LogError as exc:
        say(f"rigd replay: {exc}")
        return None
    for lg in logs:
        for loss in lg.losses():
            say(f"rigd replay: {lg.path}: {loss}")
    return logs


def main(args) -> int:
    from .plot import PlotError, check_out

    try:
        if args.plot:
            check_out(args.plot)  # the format and place refused before any work
    except PlotError as exc:
        say(f"rigd replay: {exc}")
        return EXIT_USAGE
    from ..summary import render, to_json

    logs = read_or_say(args.logs)
    if logs is None:
        return EXIT_USAGE
    if args.csv and len(logs) != 1:
        say("rigd replay: --csv takes exactly one log")
        return EXIT_USAGE
    if args.rerun and args.rerun.startswith("save:") and len(logs) != 1:
        say("rigd replay: --rerun save:PATH takes exactly one log")
        return EXIT_USAGE
    window = tuple(args.window) if getattr(args, "window", None) else None
    if window is not None and not (math.isfinite(window[0]) and math.isfinite(window[1])
                                   and window[0] < window[1]):
        say("rigd replay: --window T0 T1 needs finite T0 < T1")
        return EXIT_USAGE
    sums = []
    for lg in logs:
        try:
            sums.append(summary_of(lg, window))
        except LogError as exc:  # its config does not load (names the log and the field)
            say(f"rigd replay: {exc}")
            return EXIT_USAGE
    if args.json:
        say(to_json(sums[0] if len(sums) == 1 else sums), out=True)
    elif len(sums) == 1:
        say(render(sums[0]), out=True)
    else:
        say(comparison(logs, sums), out=True)
    try:
        if args.csv:
            from .export import samples_csv
            from .run import Run

            samples_csv(Run(logs[0]), args.csv)
        if args.plot:
            from ..logs import Run
            from .plot import plot

            plot([Run(lg) for lg in logs], args.plot, window=sums[0]["ss_window_s"])
        if args.rerun:
            for lg in logs:
                to_rerun(lg, args.rerun)
    except ImportError as exc:
        say(f"rigd replay: {exc.name} is not installed (--plot needs the tools extra: "
            f"pip install 'rigd[tools]')")
        return EXIT_ERROR
    except (OSError, ValueError, RuntimeError, LogError) as exc:
        say(f"rigd replay: {exc}")
        return EXIT_ERROR
    return EXIT_OK

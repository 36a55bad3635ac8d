"""`rigd emulate --config F`: serve the simulated rig as the device F's [driver] talks to, as
F's [emulator] says, so `rigd emulate --config F &` then `rigd --config F` is a
hardware-in-the-loop run; `rigd emulate --config F --run [ARGS]` runs the daemon on F in the
same process beside it (python-can's virtual bus does not cross processes)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from ..errors import EXIT_DRIVER, EXIT_OK, EXIT_USAGE


def register(sub) -> None:
    from . import _config_args

    p = sub.add_parser("emulate", help="serve the simulated rig over F's driver protocol "
                       "(serial DAQ on a pty, or its real firmware on simavr; Modbus TCP/RTU; "
                       "CAN node) for HIL runs", allow_abbrev=False)
    _config_args(p)
    p.add_argument("--duration", type=float, metavar="S",
                   help="stop after S seconds (default: until SIGINT/SIGTERM)")
    p.add_argument("--run", nargs=argparse.REMAINDER, metavar="ARGS",
                   help="then run the daemon on the same config (and --set) in this process, "
                        "with the run's ARGS (--json, --duration, --log, ...); the emulator "
                        "stops when the run ends, its lines go to stderr, the exit code is "
                        "the run's. The one way for a CAN `virtual` bus")
    p.set_defaults(func=cmd_emulate)


def _stderr_log(msg: str) -> None:
    """One write per line, newline included: the meter's line, said from a signal handler,
    never lands inside another line."""
    sys.stderr.write(f"rigd emulate: {msg}\n")
    sys.stderr.flush()


def _run_argv(args) -> list[str]:
    """`rigd run` argv of the config this emulator serves, then --run's own ARGS."""
    from . import UNSUPERVISED_FLAG

    argv = ["run", *(["--config", args.config] if args.config else [])]
    argv += [a for s in args.sets for a in ("--set", s)]
    return argv + ([UNSUPERVISED_FLAG] if args.unsupervised else []) + list(args.run)


def cmd_emulate(args) -> int:
    from . import _load

    if args.run is not None and args.duration is not None:
        print("rigd emulate: --duration with --run: the run's length goes after --run "
              "(--run --duration S); the emulator stops when the run ends", file=sys.stderr)
        return EXIT_USAGE
    cfg = _load(args)
    if cfg is None:
        return EXIT_USAGE
    from rigd.drivers.emulators import make
    from rigd.drivers.emulators.pty_link import LinkError
    from rigd.drivers.emulators.rig import stdout_log

    if cfg.driver.kind == "can" and cfg.driver.interface == "virtual" and args.run is None:
        print("rigd emulate: python-can's virtual bus lives in one process, so no separate "
              "daemon can share it: `rigd emulate --config F --run` plays the CAN node and "
              "runs the daemon beside it", file=sys.stderr)
        return EXIT_USAGE
    log = stdout_log if args.run is None else _stderr_log  # --run: stdout is the run's
    try:
        emu = make(cfg.driver, cfg.rig.tanks, log=log, emulator=cfg.emulator)
    except ValueError as exc:
        print(f"rigd emulate: {exc}", file=sys.stderr)
        return EXIT_USAGE
    done = threading.Event()
    if args.run is None:  # with --run, the daemon's own signal handling applies
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: done.set())
    rig = getattr(emu, "rig", None)
    if rig is not None:  # the rehearsal's ruler and voltmeter (rigd calibrate)
        signal.signal(signal.SIGUSR1, lambda *_: log(rig.meter()))
    try:
        emu.start()
    except LinkError as exc:  # the path or port to serve at is not ours to take: usage
        print(f"rigd emulate: cannot start: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"rigd emulate: cannot start: {exc}", file=sys.stderr)
        return EXIT_DRIVER
    try:
        if args.run is not None:
            from . import main

            return main(_run_argv(args))
        done.wait(args.duration)
    finally:
        emu.stop()
    return EXIT_OK

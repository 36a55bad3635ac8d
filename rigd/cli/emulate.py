"""`rigd emulate --config F`: serve the simulated rig as the device F's [driver] talks to, so
`rigd emulate --config F &` then `rigd --config F` is a hardware-in-the-loop run."""

from __future__ import annotations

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
    p.set_defaults(func=cmd_emulate)


def cmd_emulate(args) -> int:
    from . import _load

    cfg = _load(args)
    if cfg is None:
        return EXIT_USAGE
    from rigd.drivers.emulators import make
    from rigd.drivers.emulators.pty_link import LinkError

    if cfg.driver.kind == "can" and cfg.driver.interface == "virtual":
        print("rigd emulate: python-can's virtual bus lives in one process, so no separate "
              "emulator can share it: with driver.emulator.in_process = true, `rigd --config F` "
              "starts the CAN node inside the daemon", file=sys.stderr)
        return EXIT_USAGE
    try:
        emu = make(cfg.driver, cfg.rig.tanks)
    except ValueError as exc:
        print(f"rigd emulate: {exc}", file=sys.stderr)
        return EXIT_USAGE
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    rig = getattr(emu, "rig", None)
    if rig is not None:  # the rehearsal's ruler and voltmeter (rigd calibrate)
        from rigd.drivers.emulators.rig import stdout_log

        signal.signal(signal.SIGUSR1, lambda *_: stdout_log(rig.meter()))
    try:
        emu.start()
    except LinkError as exc:  # the path or port to serve at is not ours to take: usage
        print(f"rigd emulate: cannot start: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"rigd emulate: cannot start: {exc}", file=sys.stderr)
        return EXIT_DRIVER
    try:
        done.wait(args.duration)
    finally:
        emu.stop()
    return EXIT_OK

"""`rigd calibrate --config F`: the config, the driver (its levels read raw), the session, the
tables on stdout (the questions and the figures on stderr), `--write` into F; and each way
out as the daemon's: a config or answer error exit 2, a link fault its code (3), a level above
safety.level_high 4, Ctrl-C / SIGTERM 130 with nothing written; the pumps at 0 V on every one.
"""

from __future__ import annotations

import signal
import sys
from typing import Any

from ..errors import (EXIT_DRIVER, EXIT_ERROR, EXIT_INTERRUPTED, EXIT_OK, EXIT_SAFETY,
                      EXIT_USAGE, SafetyTrip, fault_ending)

MAX_SAMPLES = 10_000


def main(args: Any) -> int:
    from ..cli import _load
    from .session import Options

    cfg = _load(args)
    if cfg is None:
        return EXIT_USAGE
    d = cfg.driver
    if not (isinstance(getattr(d, "levels", None), list) and isinstance(
            getattr(d, "pumps", None), list)):
        return _usage(f"driver kind {d.kind!r} has no [[driver.levels]] / [[driver.pumps]] "
                      "to calibrate (the serial, Modbus and CAN drivers have; rehearse on "
                      "`rigd emulate --config F`)")
    try:
        opts = Options(samples=_samples(args.samples), pump_v=_pump_v(args.pump_v, d, cfg),
                       yes=args.yes)
    except ValueError as exc:
        return _usage(str(exc))
    return _session(cfg, opts, args)


def _session(cfg: Any, opts: Any, args: Any) -> int:
    from ..build import driver as build_driver
    from ..drivers.base import DriverError
    from .fit import FitError, tables
    from .session import AnswerError, Operator, Stopped, calibrate, interactive, raw_levels

    def stop(signum, _frame):
        raise Stopped(f"stopped by {signal.Signals(signum).name}")

    signal.signal(signal.SIGTERM, stop)
    op = Operator(sys.stdin, sys.stderr, interactive(sys.stdin))
    try:
        driver = build_driver(cfg.model_copy(update={"driver": raw_levels(cfg.driver)}))
    except Exception as exc:  # noqa: BLE001 - as the daemon: a driver that cannot be built
        return _said(f"driver {cfg.driver.kind!r} could not be built: {type(exc).__name__}: "
                     f"{exc}", EXIT_DRIVER)
    where = getattr(cfg.driver, "where", None)
    op.say(f"rigd calibrate: {where() if where else cfg.driver.kind}, {cfg.rig.tanks} "
           f"tank(s), {opts.samples} samples a level point")
    try:
        levels, pumps = calibrate(cfg, driver, op, opts)
    except (KeyboardInterrupt, Stopped) as exc:
        why = "stopped by Ctrl-C" if isinstance(exc, KeyboardInterrupt) else str(exc)
        return _said(f"{why}: pumps at 0 V, nothing written", EXIT_INTERRUPTED)
    except (AnswerError, FitError) as exc:
        return _said(f"{exc}: pumps at 0 V, nothing written", EXIT_USAGE)
    except SafetyTrip as exc:
        return _said(f"safety trip ({exc.code}): {exc}; nothing written", EXIT_SAFETY)
    except DriverError as exc:
        reason, code = fault_ending("driver", exc.code, str(exc))
        return _said(f"{reason}; nothing written", code)
    except Exception as exc:  # noqa: BLE001 - rigd's own defect: say it, exit 1
        return _said(f"internal error: {type(exc).__name__}: {exc}; pumps at 0 V, nothing "
                     "written", EXIT_ERROR)
    print(tables(levels, pumps), end="")
    if args.write:
        return _write(args.config, levels, pumps)
    op.say("rigd calibrate: not written (--write puts these tables into the config)")
    return EXIT_OK


def _write(path: str | None, levels: list, pumps: list) -> int:
    from .. import files
    from ..config.loader import MAX_BYTES
    from .write import WriteError, write

    if path is None:
        return _said("--write needs --config FILE: nothing written", EXIT_USAGE)
    try:
        where = write(path, {"levels": levels, "pumps": pumps}, MAX_BYTES)
    except (WriteError, files.FileError) as exc:
        return _said(str(exc), EXIT_USAGE)
    print(f"rigd calibrate: wrote the tables into {files.shown(where)} (its comments kept)",
          file=sys.stderr)
    return EXIT_OK


def _samples(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= MAX_SAMPLES:
        raise ValueError(f"--samples {text!r}: must be a whole number in [1, {MAX_SAMPLES}]")
    return n


def _pump_v(text: str, d: Any, cfg: Any) -> tuple[float, float]:
    import math

    from .session import PUMP_SPAN_V

    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--pump-v {text!r}: expected two voltages, e.g. 2,4") from None
    for c in d.pumps[:cfg.rig.tanks]:
        lo, hi = c.limits()
        if not all(math.isfinite(v) and lo <= v <= hi for v in (a, b)):
            raise ValueError(f"--pump-v {text!r}: each voltage must be within the pumps' "
                             f"[lo, hi] ([{lo:g}, {hi:g}] V)")
    if abs(b - a) < PUMP_SPAN_V:
        raise ValueError(f"--pump-v {text!r}: the two voltages must be at least "
                         f"{PUMP_SPAN_V:g} V apart")
    return a, b


def _usage(msg: str) -> int:
    return _said(msg, EXIT_USAGE)


def _said(msg: str, code: int) -> int:
    from ..console import say

    say(f"rigd calibrate: {msg}")
    return code

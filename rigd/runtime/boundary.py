"""The driver boundary: a driver (built in or a plugin) is checked like user input.

What a driver returns is checked where it enters the loop (rigd/runtime/loop.py does the fast test
inline; this module says what was wrong), what it raises is a driver fault whatever its type,
and the calls of the way out (safe_state, deactivate, close) run with a time bound. Each ends
the run with exit code 3 and an event `driver_<code>` that names the driver and the cause:
- `driver_contract`: read() returned something that is not a Reading of n finite-time floats;
- `driver_exception`: a call raised an exception that is not a DriverError;
- `driver_timeout`: a call did not return within its bound (the loop's watchdog, or here).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any, Callable

from rigd.drivers.base import DriverError


class DriverContractError(DriverError):
    """The driver returned something the loop cannot use."""

    code = "contract"


class DriverCrashError(DriverError):
    """The driver raised an exception that is not a DriverError."""

    code = "exception"


def describe(driver: Any) -> str:
    """`driver 'kind' (module.Class)`: how events name a driver."""
    cls = type(driver)
    return f"driver {getattr(driver, 'kind', '') or '?'!r} ({cls.__module__}.{cls.__qualname__})"


def crash(driver: Any, call: str, exc: BaseException) -> DriverCrashError:
    """A non-DriverError exception out of driver.<call>() as the driver fault it is."""
    return DriverCrashError(f"{describe(driver)} {call}() raised {type(exc).__name__}: {exc}")


def _kind(v: Any) -> str:
    text = repr(v)
    return f"{type(v).__name__} {text[:40] + '...' if len(text) > 40 else text}"


def contract(driver: Any, reading: Any, n: int, t_last: float) -> DriverContractError:
    """What is wrong with `reading` (the loop's inline test failed on it, or raised). Never
    raises: a reading whose attributes raise when read (a property, a __getattr__) is one more
    thing wrong with it, named as such."""
    try:
        return _contract(driver, reading, n, t_last)
    except Exception as exc:  # noqa: BLE001 - the driver's object, whatever it does
        try:
            who = describe(driver)
        except Exception:  # noqa: BLE001 - a `kind` that raises too
            who = f"driver ({type(driver).__module__}.{type(driver).__qualname__})"
        return DriverContractError(f"{who} read() returned a {type(reading).__name__} that "
                                   f"raised {type(exc).__name__} when read: {exc}")


def _contract(driver: Any, reading: Any, n: int, t_last: float) -> DriverContractError:
    head = f"{describe(driver)} read() returned "
    levels = getattr(reading, "levels", None)
    t = getattr(reading, "t", None)
    if levels is None or t is None:
        why = f"{_kind(reading)}, not a Reading (t, levels)"
    elif not isinstance(t, (int, float)) or isinstance(t, bool):
        why = f"a sample time of {_kind(t)}, not a number"
    elif not math.isfinite(t):
        why = f"a sample time of {t}: not finite"
    elif t < t_last:
        why = f"a sample time of {t!r} s, earlier than the last one ({t_last!r} s)"
    elif not hasattr(levels, "__len__") or isinstance(levels, (str, bytes)):
        why = f"levels of {_kind(levels)}, not a sequence of {n} floats"
    elif len(levels) != n:
        why = f"{len(levels)} level(s), expected {n}"
    else:
        bad = [i for i, v in enumerate(levels) if not isinstance(v, float)]
        stale = getattr(reading, "stale", ())
        if bad:
            i = bad[0]
            why = f"level {i + 1} as {_kind(levels[i])}, expected a float [cm]"
        elif stale and len(stale) != n:
            why = f"{len(stale)} stale flag(s), expected {n}"
        else:
            why = "a reading the loop could not use"
    return DriverContractError(head + why)


def bounded(fn: Callable[[], Any], timeout_s: float, name: str,
            abort: Callable[[], bool] | None = None) -> tuple[bool, BaseException | None]:
    """Run fn() on a helper thread for at most timeout_s (less if abort() turns true):
    (True, None) when it returned, (True, exc) when it raised, (False, None) when it is still
    running; then it is abandoned (a daemon thread) and never waited for again."""
    box: list[BaseException | None] = []

    def call() -> None:
        try:
            fn()
            box.append(None)
        except BaseException as exc:  # noqa: BLE001 - whatever a driver raises is reported
            box.append(exc)

    th = threading.Thread(target=call, name=f"rigd-{name}", daemon=True)
    th.start()
    end = time.monotonic() + timeout_s
    while th.is_alive():
        left = end - time.monotonic()
        if left <= 0 or (abort is not None and abort()):
            break
        th.join(min(left, 0.05))
    if box:
        return True, box[0]
    return False, None

"""The guided calibration against the driver: one thread owns the driver and, every PERIOD_S,
writes the pumps' command and reads the level channels raw (so a device's output watchdog
stays fed and a dead link is met while the operator is typing); the main thread asks the
operator and fits (fit.py).

Levels: per tank, two marks. The operator brings the level to a mark (outlet shut, by hand or
with `pump V S`, which runs that tank's pump at V volts for S seconds) and types it in cm; the
raw channel is averaged over `samples` readings. Pumps: per pump, the others at 0 V, two
voltages by the config's present calibration; the operator types what a voltmeter across the
pump reads. The level guard (safety.level_high, by the best calibration known) stops a pump
that would overfill a tank. Pumps at 0 V by the config's calibration on every way out.
"""

from __future__ import annotations

import math
import queue
import sys
import threading
from dataclasses import dataclass
from typing import Any, Callable, Sequence, TextIO

from ..console import shown, shown_lines
from ..errors import EXIT_USAGE, RigdError, SafetyTrip
from .fit import Point, channel_table, line, noise

PERIOD_S = 0.05  # one write and one read of the device
SETTLE_S = 1.0  # a pump's command before its voltage is asked (the amplifier settles)
MAX_PUMP_S = 600.0  # the longest `pump V S` fill
LEVEL_SPAN_CM = 1.0  # two level marks at least this far apart
PUMP_SPAN_V = 0.5  # two pump voltages at least this far apart
MAX_LINE = 1024  # characters of one answer


class Stopped(RigdError):
    """A signal stopped the calibration (SIGTERM; Ctrl-C is KeyboardInterrupt)."""


class AnswerError(RigdError, ValueError):
    """An answer from a script (stdin not a terminal) that is not what was asked, or stdin
    ended before it."""

    exit_code = EXIT_USAGE


@dataclass(frozen=True)
class Options:
    samples: int = 40  # raw readings averaged per level point
    pump_v: tuple[float, float] = (2.0, 4.0)  # the two voltages of each pump
    yes: bool = False  # run the pumps without asking first


class Rig:
    """The driver, owned by one thread: command(u) holds pump voltages [V] (the config's
    calibration), collect(n) the next n raw level readings; fault is what ended the thread."""

    def __init__(self, driver: Any, n: int, guard: Callable[[list[float]], str | None]) -> None:
        self.driver, self.n, self.guard = driver, n, guard
        self.fault: BaseException | None = None
        self._u = [0.0] * n
        self._cond = threading.Condition()
        self._readings: list[list[float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="calibrate-io", daemon=True)

    def start(self) -> None:
        self._call("open", self.driver.open)
        self._call("activate", self.driver.activate)
        self._thread.start()

    def _call(self, name: str, fn: Callable[[], Any]) -> Any:
        """A driver call; what it raises that is not a DriverError is the crash it is."""
        from ..runtime.boundary import crash
        from ..drivers.base import DriverError

        try:
            return fn()
        except DriverError:
            raise
        except Exception as exc:  # noqa: BLE001 - a driver's defect, a driver fault (exit 3)
            raise crash(self.driver, name, exc) from None

    def command(self, u: Sequence[float]) -> None:
        with self._cond:
            self._u = [float(v) for v in u]

    def zero(self) -> None:
        self.command([0.0] * self.n)

    def collect(self, count: int) -> list[list[float]]:
        """The next count raw readings (each a list, one value per level channel)."""
        with self._cond:
            start = len(self._readings)
            while len(self._readings) < start + count:
                self.check()
                self._cond.wait(0.1)
            return self._readings[start:start + count]

    def check(self) -> None:
        if self.fault is not None:
            raise self.fault

    def hold(self, seconds: float) -> None:
        """Wait seconds of readings (the command as it is), raising the fault if one comes."""
        self.collect(max(1, math.ceil(seconds / PERIOD_S)))

    def _run(self) -> None:
        t = 0.0
        while not self._stop.is_set():
            try:
                with self._cond:
                    u = list(self._u)
                self._call("write", lambda: self.driver.write(t, u))
                raw = [float(v) for v in self._call("read", lambda: self.driver.read(t)).levels]
            except Exception as exc:  # noqa: BLE001 - reported by the main thread
                self.fault = exc
                break
            trip = self.guard(raw)
            if trip is not None:
                self.fault = SafetyTrip("level_high", trip)
                break
            with self._cond:
                self._readings.append(raw)
                self._cond.notify_all()
            self._stop.wait(PERIOD_S)
            t += PERIOD_S

    def close(self) -> None:
        """Pumps to 0 V (the config's calibration), the thread stopped, the driver closed."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)
        try:
            self.driver.safe_state()
            self.driver.deactivate()
        finally:
            self.driver.close()


class Operator:
    """Questions on `out`, answers from `inp` (a terminal: asked again after a bad answer; a
    script: AnswerError naming the line). Lines are read by a thread, so the driver's faults
    are met while waiting."""

    def __init__(self, inp: TextIO, out: TextIO, interactive: bool) -> None:
        self.out, self.interactive, self.line_no = out, interactive, 0
        self._lines: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, args=(inp,), name="calibrate-stdin",
                         daemon=True).start()

    def _read(self, inp: TextIO) -> None:
        try:  # a line longer than MAX_LINE comes as several (each a bad answer), not unbounded
            for text in iter(lambda: inp.readline(MAX_LINE), ""):
                self._lines.put(text)
        except (OSError, ValueError):
            pass
        self._lines.put(None)

    def say(self, text: str) -> None:
        print(shown_lines(text), file=self.out, flush=True)

    def ask(self, question: str, parse: Callable[[str], Any], rig: Rig) -> Any:
        while True:
            self.say(f"? {question}")
            while True:
                rig.check()
                try:
                    line = self._lines.get(timeout=0.1)
                    break
                except queue.Empty:
                    continue
            if line is None:
                raise AnswerError(f"stdin ended before the answer to: {shown(question, 60)}")
            self.line_no += 1
            try:
                return parse(line.strip())
            except ValueError as exc:
                if not self.interactive:
                    raise AnswerError(f"stdin line {self.line_no} ('{shown(line.strip(), 40)}'"
                                      f"): {exc}") from None
                self.say(f"  {exc}; again:")


def _number(text: str, what: str, lo: float, hi: float) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"not a number of {what}") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{what} must be in [{lo:g}, {hi:g}]")
    return v


def level_answer(max_v: float) -> Callable[[str], float | tuple[float, float]]:
    """A level in cm, or `pump V S` (the pump's volts and seconds)."""
    def parse(text: str) -> float | tuple[float, float]:
        words = text.split()
        if words[:1] == ["pump"]:
            if len(words) != 3:
                raise ValueError("expected `pump V S`, e.g. pump 4 5")
            return (_number(words[1], "volts", 0.0, max_v),
                    _number(words[2], "seconds", 0.0, MAX_PUMP_S))
        return _number(text, "cm", -10.0, 100.0)
    return parse


def calibrate(cfg: Any, driver: Any, op: Operator, opts: Options
              ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The fitted [[driver.levels]] and [[driver.pumps]] tables of cfg's driver, talking to
    `driver` (cfg's, its level channels uncalibrated: raw in, so no old limit trips)."""
    n, d = cfg.rig.tanks, cfg.driver
    levels_cal = [(c.gain, c.offset) for c in d.levels[:n]]  # the guard's, until refitted
    high = cfg.safety.level_high

    def guard(raw: list[float]) -> str | None:
        for i, (r, (g, o)) in enumerate(zip(raw, levels_cal)):
            if g * r + o > high:
                return (f"tank {i + 1} at {g * r + o:.2f} cm, above safety.level_high "
                        f"({high:g} cm): pumps at 0 V")
        return None

    rig = Rig(driver, n, guard)
    try:
        rig.start()
        levels = []
        for i, c in enumerate(d.levels[:n]):
            gain, offset = _level(i, c, d.pumps[i].limits()[1], rig, op, opts)
            levels_cal[i] = (gain, offset)
            levels.append(channel_table(_given(c), gain, offset))
        go = opts.yes or op.ask(f"the pumps run next, one at a time, at {opts.pump_v[0]:g} V "
                                f"and {opts.pump_v[1]:g} V (coupling valve as you set it): "
                                f"type y to go on, n to keep their calibration", _yes, rig)
        pumps = [channel_table(_given(c), *(_pump(i, c, rig, op, opts) if go else
                                            (c.gain, c.offset)))
                 for i, c in enumerate(d.pumps[:n])]
    finally:
        rig.close()
    return levels, pumps


def _level(i: int, c: Any, pump_hi: float, rig: Rig, op: Operator, opts: Options
           ) -> tuple[float, float]:
    pts: list[Point] = []
    parse = level_answer(min(pump_hi, 100.0))
    while len(pts) < 2:
        ans = op.ask(f"tank {i + 1}, level {len(pts) + 1} of 2: bring it to a mark (outlet "
                     f"shut) and type the level in cm, or `pump V S` to run pump {i + 1} at V "
                     f"volts for S seconds first", parse, rig)
        if isinstance(ans, tuple):
            volts, seconds = ans
            rig.command([volts if j == i else 0.0 for j in range(rig.n)])
            try:
                rig.hold(seconds)
            finally:
                rig.zero()
            rig.hold(SETTLE_S)  # the 0 V on the pump, the water still, before the mark is read
            continue
        mean, spread = noise([r[i] for r in rig.collect(opts.samples)])
        pts.append(Point(mean, ans, spread))
        op.say(f"  tank {i + 1}: raw {mean:.6g} (spread {spread:.3g}) at {ans:g} cm")
    gain, offset = line(f"driver.levels[{i}]", *pts, LEVEL_SPAN_CM)
    op.say(f"  driver.levels[{i}]: gain {gain:.6g} cm per raw unit, offset {offset:.6g} cm "
           f"(was {c.gain:.6g}, {c.offset:.6g})")
    return gain, offset


def _pump(i: int, c: Any, rig: Rig, op: Operator, opts: Options) -> tuple[float, float]:
    pts = []
    for volts in opts.pump_v:
        raw = _raw(c, volts)
        rig.command([c.gain * raw + c.offset if j == i else 0.0 for j in range(rig.n)])
        rig.hold(SETTLE_S)
        v = op.ask(f"pump {i + 1} at {volts:g} V by the config's calibration (raw {raw:g}), "
                   f"the others at 0 V: what does a voltmeter across pump {i + 1} read [V]?",
                   lambda t: _number(t, "volts", -100.0, 100.0), rig)
        pts.append(Point(raw, v))
    rig.zero()
    gain, offset = line(f"driver.pumps[{i}]", *pts, PUMP_SPAN_V)
    op.say(f"  driver.pumps[{i}]: gain {gain:.6g} V per raw unit, offset {offset:.6g} V "
           f"(was {c.gain:.6g}, {c.offset:.6g})")
    return gain, offset


def _raw(c: Any, volts: float) -> float:
    """The raw output the driver writes for volts by channel c's calibration (its [lo, hi]
    clamp), rounded as the device's integer registers or counts are."""
    lo, hi = c.limits()
    raw = (min(max(volts, lo), hi) - c.offset) / c.gain
    return raw if getattr(c, "type", None) == "float32" else float(round(raw))


def _yes(text: str) -> bool:
    if text.lower() not in ("y", "yes", "n", "no"):
        raise ValueError("expected y or n")
    return text.lower() in ("y", "yes")


def _given(c: Any) -> dict[str, Any]:
    return c.model_dump(mode="json", by_alias=True, exclude_none=True)


def raw_levels(driver_cfg: Any) -> Any:
    """driver_cfg with its level channels uncalibrated (gain 1, offset 0, no limits): the
    driver then reads raw values, whatever the config's calibration says they mean."""
    ident = {"gain": 1.0, "offset": 0.0, "lo": None, "hi": None}
    return driver_cfg.model_copy(update={
        "levels": [c.model_copy(update=ident) for c in driver_cfg.levels]})


def interactive(stream: TextIO = sys.stdin) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False

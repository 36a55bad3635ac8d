"""The command path: a request validated where it arrives, queued, applied by the loop.

Any thread (the endpoint, a schedule, a config reload) calls Controls.submit(): the params are
validated by the method's model (methods.parse) and the command joins `inbox` (a reload's
safety, log and Rerun changes join it as the internal command `retune`, Controls.internal).
The loop, in the update phase of its next tick, calls apply(t) when the inbox is not empty or a timed action
is due (`next_at`: the [[commands]] schedule, a reference at a later rig time, the end of a
blend): an idle tick pays one truth test and one float compare. Each command is checked against
the loop's state, then committed whole, or refused with nothing changed (counted, and the
client told). Every applied command is an event `cmd_<method>` naming its sender and params, at
the rig time of the tick it changed.

Controls owns the mode (auto, manual, hold) and the laws that ran in this run; the ControlLaw
keeps owning its state, changed only through its attributes in the loop's own thread.
"""

from __future__ import annotations

import heapq
import itertools
import json
import math
import threading
import time
from collections import deque
from functools import partial
from operator import itemgetter
from typing import Any, Callable

from rigd.control import controllers
from rigd.control.params import At
from rigd.control.signal_spec import build as build_signal, within
from rigd.control.signals import Constant

from ..runtime.record import fields
from ..summary import so_far  # here, not at the first `summary`: no import while ticking
from .methods import METHODS, Invalid, invalid, parse
from .transfer import Blend, ManualPumps, Ramp, shifted
from ..errors import RigdError

PHASE_WORDS = {"open_loop": "open loop", "closed_loop": "closed loop", "manual": "manual",
               "hold": "hold"}


def phase_text(p: dict[str, Any]) -> str:
    """A phase (Controls.phase) in words; summary.timeline reads the first words and `law X`."""
    law = p["law"]
    if p["name"] == "open_loop":
        until = p.get("until_s")
        return (f"open loop until {until:g} s, then law {law}" if until is not None
                else f"open loop, law {law} (the loop does not close by itself)")
    if p["name"] == "closed_loop":
        return f"closed loop, law {law}"
    return f"{PHASE_WORDS[p['name']]}, law {law} after " + (
        "auto" if p["name"] == "manual" else "resume")

Reply = Callable[[Any, Exception | None], None]  # (result, error), called on the loop thread
# commands waiting for a tick, more are refused (busy); and, on the virtual clock, the timed
# actions applied in one tick, the rest due at the next (a count: the same for every run)
MAX_QUEUE = 64
# on a wall or device clock, the share of the period one tick's commands may take: the rest
# wait for the next ticks, in order (a count alone was not a bound: 64 marks a tick cost 2-10
# ms at 1 kHz, and 10,000 at one instant put the loop 0.2 s behind, 1 s on a loaded machine)
COMMAND_SHARE = 0.25
POLL_S = 0.1  # how often a pending resume or an unfinished ramp or blend is looked at
HISTORY_HZ, HISTORY_S = 10.0, 300.0  # the recent samples a page starts its plots from
RECENT_ROWS = 600  # at most this many in a reply (about a plot's width in pixels)


class Busy(RigdError):
    """The command queue is full."""


class Pending:
    """A queued command; `take` (loop) and `cancel` (a client that stopped waiting) race under
    one lock, so a command is either applied or dropped, never both."""

    __slots__ = ("method", "params", "by", "reply", "joined", "_lock", "_state")

    def __init__(self, method: str, params, by: str, reply: Reply | None) -> None:
        self.method, self.params, self.by, self.reply = method, params, by, reply
        self.joined = False  # queued with the next one: the tick that applies it applies that
        self._lock = threading.Lock()
        self._state = 0  # 0 queued, 1 taken, 2 cancelled

    def take(self) -> bool:
        with self._lock:
            if self._state:
                return False
            self._state = 1
            return True

    def cancel(self) -> bool:
        """True when the command will not be applied."""
        with self._lock:
            if self._state == 0:
                self._state = 2
            return self._state == 2


class Tap:
    """A sink: the loop's newest record and the run's recent events, for status and the
    subscribers. submit is a one-slot deque's append, a C call: ~130 instructions on the tick
    where a Python method costs ~770 (cachegrind, python -m benchmarks api)."""

    name = "api"

    def __init__(self) -> None:
        self._last: deque = deque(maxlen=1)  # append and [-1] are atomic under the GIL
        self.submit = self._last.append
        self.events: deque = deque(maxlen=512)
        self._seq = itertools.count()  # next() is atomic: events come from several threads

    @property
    def last(self) -> tuple | None:
        try:
            return self._last[-1]
        except IndexError:
            return None

    def event(self, t: float, severity: str, code: str, message: str) -> None:
        self.events.append((next(self._seq), t, severity, code, message))


def _dump(params) -> str:
    """The params as compact JSON, ASCII only (a note's control or bidi characters escaped,
    never raw on an operator's terminal); a pydantic model's own encoder first, a third the
    cost (an internal command's params, a reload's Retune, have model_dump alone)."""
    encode = getattr(params, "model_dump_json", None)
    text = encode(exclude_none=True) if encode is not None else ""
    if text and text.isascii():
        return text
    return json.dumps(params.model_dump(mode="json", exclude_none=True), separators=(",", ":"))


def _command(method: str, params: Any) -> Any:
    """A client's or a schedule's command, its params validated (Invalid names the field)."""
    m = METHODS.get(method)
    if m is None or m.kind != "command":
        raise Invalid(f"{method!r} is not a command")
    return parse(method, params)


def _internal(method: str, params: Any) -> Any:
    """A command only rigd makes (INTERNAL); its params carry their own apply."""
    if method not in INTERNAL:
        raise Invalid(f"{method!r} is not an internal command")
    return params


class Controls:
    """The loop's command path (module docstring). Built from the loop's parts
    (rigd.runtime.parts.LoopParts), then handed to the Loop with them."""

    def __init__(self, cfg, loop, model, log=None) -> None:
        self.cfg, self.loop = cfg, loop
        self.law, self.refs, self.sup = loop.law, loop.refs, loop.supervisor
        self.n, self.period_s = len(loop.refs), loop.period_s
        self.model = model  # the nominal model laws are built on (a switch, a reset)
        self.fields = fields(self.n)
        self.inbox: deque[Pending] = deque()
        self.tap = Tap()
        self.plotted = ["t", *(f"{k}{i}" for k in ("y", "yr", "u") for i in range(1, self.n + 1))]
        self._pick = itemgetter(*(self.fields.index(k) for k in self.plotted))
        self.history: deque[tuple] = deque(maxlen=int(HISTORY_HZ * HISTORY_S))
        self._kept: tuple | None = None
        self.next_at = math.inf
        self._timers: list[tuple[float, int, Callable[[float], None]]] = []
        self._seq = itertools.count()
        virtual = cfg.loop.clock == "virtual"
        self._budget_ns = 0 if virtual else max(1, int(COMMAND_SHARE * self.period_s * 1e9))
        self.mode = "auto"  # auto | manual | hold
        self.kind = cfg.controller.kind  # the closed-loop law (in manual and hold: to return to)
        self.laws = {self.kind: loop.law.controller}  # every law that ran, its state kept
        self._manual: ManualPumps | None = None
        self._held_from = "auto"
        self._resume_pending = False
        specs = (cfg.reference.tank1, cfg.reference.tank2)[:self.n]
        self.references: list[dict] = [{"signal": s.model_dump(mode="json")} for s in specs]
        self.applied = self.rejected = 0
        self.log = log  # the MCAP sink, or None: where it writes, what it dropped so far
        self.endpoint: dict[str, Any] = {}  # where it listens (set by the endpoint)
        self.page_url: str | None = None  # set by the endpoint when it serves the page
        self.wall0 = time.monotonic()
        self.ref_offset_s = 0.0  # a resumed run's reference time at t = 0 (rigd.service)
        self.said_phase: tuple[str, str] | None = None  # the last phase event's (name, law)
        self._deferred: dict[int, tuple] = {}  # tank -> (signal, y0, rate): ramps due at closing
        self._at(0.0, self._first_tick)  # a resumed run's law is closed by then (rigd.service)
        for e in cfg.commands:
            self._at(e.at_s, partial(self._scheduled, e))
        loop.sinks.append(self.tap)

    # ---- any thread ----------------------------------------------------------------------

    def submit(self, method: str, params: Any, by: str, reply: Reply | None = None) -> Pending:
        """Validate and queue a command; Invalid (the field named) or Busy refuse it now."""
        return self._queue([Pending(method, _command(method, params), by, reply)])

    def internal(self, method: str, params: Any, by: str) -> Pending:
        """Queue a command rigd makes itself (a SIGHUP reload's `retune`): not a method a
        client or a schedule can name; `params` carries its own apply(controls, t)."""
        return self._queue([Pending(method, _internal(method, params), by, None)])

    def submit_together(self, cmds: list[tuple[str, Any]], internal: tuple[str, Any] | None,
                        by: str) -> None:
        """Validate and queue commands one tick applies together (a SIGHUP reload's), and
        `internal` after them: all or none (Invalid, Busy)."""
        items = [Pending(m, _command(m, p), by, None) for m, p in cmds]
        if internal is not None:
            items.append(Pending(internal[0], _internal(*internal), by, None))
        self._queue(items)

    def notice(self, severity: str, code: str, message: str) -> None:
        """An event from another thread (the API gateway's end), logged at the next tick."""
        self._queue([Pending("notice", (severity, code, message), "rigd", None)])

    def _queue(self, items: list[Pending]) -> Pending:
        """Queue items, all or none (Busy), in one deque.extend that the loop's thread never
        sees half done; each but the last joined to the next, so the tick's share does not
        split them. Returns the last."""
        if len(self.inbox) + len(items) > MAX_QUEUE:
            raise Busy(f"{MAX_QUEUE} commands already wait for the loop" if len(items) == 1 else
                       f"{len(self.inbox)} commands already wait for the loop (at most "
                       f"{MAX_QUEUE}): not room for {len(items)} more")
        for p in items[:-1]:
            p.joined = True
        self.inbox.extend(items)
        return items[-1]

    # ---- the loop's thread ---------------------------------------------------------------

    def apply(self, t: float) -> float:
        """Apply what is queued, then what is due at rig time t, within this tick's share
        (COMMAND_SHARE of the period of wall time; on the virtual clock MAX_QUEUE timed
        actions): at least one runs, the rest stay in order for the next tick. Returns when to
        be called next without a queued command (now, when some due ones wait)."""
        inbox, timers, budget = self.inbox, self._timers, self._budget_ns
        end = time.monotonic_ns() + budget if budget else 0
        ran = False
        while inbox:
            p = inbox.popleft()
            if p.take():
                self._run(p.method, p.params, p.by, t, p.reply)
                ran = True
                if budget and not p.joined and time.monotonic_ns() >= end:
                    break
        n = 0  # timed actions this tick
        while timers and timers[0][0] <= t + 1e-9:
            if budget:
                if (ran or n) and time.monotonic_ns() >= end:
                    break
            elif n >= MAX_QUEUE:
                break
            heapq.heappop(timers)[2](t)
            n += 1
        self.next_at = timers[0][0] if timers else math.inf
        return self.next_at

    def _scheduled(self, e, t: float) -> None:
        self._run(e.method, e.params, "schedule", t, None)

    def finish(self, t: float) -> None:
        """At the run's end (the loop's way out): the [[commands]] entries due by t that no
        tick applied (a burst longer than its ticks' share, a stop or a trip first) said in a
        warning, not lost unsaid."""
        due = [at for at, _, a in self._timers if at <= t + 1e-9
               and getattr(a, "func", None) == self._scheduled]
        if due:
            self.loop.event(t, "warning", "schedule_unapplied",
                            f"{len(due)} [[commands]] entries due from t = {min(due):.3f} s "
                            f"were not applied: the run ended first")

    def _at(self, t: float, action: Callable[[float], None]) -> None:
        heapq.heappush(self._timers, (t, next(self._seq), action))
        self.next_at = self._timers[0][0]

    def _run(self, method: str, params, by: str, t: float, reply: Reply | None) -> None:
        try:
            result = APPLY[method](self, params, t, by)
        except Invalid as exc:
            self.rejected += 1
            if reply is None:
                self.loop.event(t, "warning", "command_rejected", f"{method} by {by}: {exc}")
            else:
                reply(None, exc)
            return
        except Exception as exc:  # noqa: BLE001 - a defect: refused and said, the loop goes on
            self.rejected += 1
            why = f"{method} by {by}: internal error {type(exc).__name__}: {exc}"
            self.loop.event(t, "error", "command_failed", why)
            if reply is not None:
                reply(None, RuntimeError(why))
            return
        if result is None:  # a notice: its own event, not a command
            return
        self.applied += 1
        self.loop.event(t, "info", f"cmd_{method}", f"by {by}: {_dump(params)}")
        self.note_phase(t)
        if reply is not None:
            reply({"t": t, **result}, None)

    # ---- the phase: what acts on the pumps (status, watch, the page, the summary) ---------

    def phase(self, t: float) -> dict[str, Any]:
        """The phase at rig time t: open_loop (until_s: when the loop closes, None: not in
        this run), closed_loop, manual or hold; `law`: the closed-loop law, acting or next."""
        name, until = self.mode, None
        if self.mode == "auto":
            until = self.law.open_loop_until_s
            feedback = controllers.law(self.kind).feedback
            name = "closed_loop" if t >= until and feedback else "open_loop"
            until = until if name == "open_loop" and feedback and until < math.inf else None
        return {"name": name, "until_s": until, "law": self.kind}

    def note_phase(self, t: float) -> None:
        """An event `phase` when the phase or the law changed at this tick (the summary's
        timeline); the loop closing starts the ramps asked for while it was open."""
        p = self.phase(t)
        key = (p["name"], p["law"])
        if key == self.said_phase:
            return
        self.said_phase = key
        self.loop.event(t, "info", "phase", phase_text(p))
        if p["name"] == "closed_loop":
            self._start_ramps(t)

    def _first_tick(self, t: float) -> None:
        self.note_phase(t)
        until = self.law.open_loop_until_s
        if t < until < math.inf:
            self._at(until, self._closing)

    def _closing(self, t: float) -> None:
        """The [open_loop] phase's end: the law steps from this tick (ControlLaw.step)."""
        if t < self.law.open_loop_until_s < math.inf:  # a tick short of it (float time)
            self._at(t + 0.5 * self.period_s, self._closing)
            return
        self.note_phase(t)

    # ---- what commands change (loop thread) ----------------------------------------------

    def reference(self, i: int, p, t: float) -> None:
        sig = build_signal(p.signal)
        if p.relative:
            sig = shifted(sig, t)
        elif self.ref_offset_s:  # a resumed run: the [reference] timeline, picked up there
            sig = shifted(sig, -self.ref_offset_s)
        self._deferred.pop(i, None)
        if p.rate_cm_s is not None:
            y0 = self.refs[i](t)[0]
            if self.phase(t)["name"] != "closed_loop":  # held at y0 until the loop closes
                self._deferred[i] = (sig, y0, p.rate_cm_s)
                sig = Constant(y0)
            else:
                sig = self._ramp(i, sig, y0, p.rate_cm_s, t)
        self.refs[i] = sig
        self.references[i] = {"signal": p.model_dump(mode="json")["signal"],
                              "since_s": t, "rate_cm_s": p.rate_cm_s, "relative": p.relative}
        if i in self._deferred:
            self.references[i]["ramp_from_s"] = None  # when the loop closes

    def _ramp(self, i: int, sig, y0: float, rate: float, t: float) -> Ramp:
        ramp = Ramp(sig, y0, rate, t)
        eta = abs(ramp.target(t)[0] - y0) / rate
        self._at(t + max(eta, self.period_s), lambda tt: self._unramp(i, ramp, tt))
        return ramp

    def _start_ramps(self, t: float) -> None:
        """The ramps asked for while the loop was open start now, from the level the tank has
        (the last sample's): the loop closes on no step of its own making."""
        rec = self.tap.last
        for i, (sig, y0, rate) in self._deferred.items():
            y = rec[self.fields.index(f"y{i + 1}")] if rec is not None else y0
            y = y if y - y == 0.0 else y0
            self.refs[i] = self._ramp(i, sig, y, rate, t)
            self.references[i]["ramp_from_s"] = t
            self.loop.event(t, "info", "ramp_started", f"tank {i + 1}: from the level "
                            f"{y:.2f} cm at {rate:g} cm/s, the loop closed")
        self._deferred.clear()

    def _unramp(self, i: int, ramp: Ramp, t: float) -> None:
        """A ramp that has met its signal gives way to it (no wrapper left on the tick)."""
        if self.refs[i] is not ramp:
            return
        if ramp.done:
            self.refs[i] = ramp.target
        else:
            self._at(t + POLL_S, lambda tt: self._unramp(i, ramp, tt))

    def take_over(self, ctrl, t: float, blend_s: float) -> None:
        """ctrl runs from this tick: started by the law's step (start() with the applied u),
        blended over blend_s. The law that ran pauses with its state."""
        c = Blend(ctrl, blend_s) if blend_s > 0.0 else ctrl
        self.law.take_over(c)
        if blend_s > 0.0:
            self._at(t + blend_s, lambda tt: self._unblend(c, tt))

    def _unblend(self, c: Blend, t: float) -> None:
        law = self.law
        if law.controller is not c:
            return  # another switch came first
        if c.r0 is not None and law.closed_for(t) >= c.blend_s:
            law.unwrap(c.inner)
        else:
            self._at(t + POLL_S, lambda tt: self._unblend(c, tt))

    def open_loop(self, source: ManualPumps) -> None:
        """The pumps from `source` until closed again; the closed-loop law pauses (no
        adaptation: nothing winds up while it does not act)."""
        self.law.drive(source)

    def close_loop(self, t: float, blend_s: float) -> None:
        self.law.release(t)
        self.take_over(self.laws[self.kind], t, blend_s)
        self.mode = "auto"

    def instance(self, kind: str, gains, reset: bool):
        """The law `kind` with `gains`: the one that ran earlier in this run (its state kept
        unless reset), or a new one."""
        ctrl = self.laws.get(kind)
        if ctrl is None:
            return controllers.law(kind).make(gains, self.model, self.period_s)
        if gains is not ctrl.gains:
            ctrl.set_gains(gains)
        if reset:
            ctrl.reset()
        return ctrl

    def starts_below_gain_max(self, method: str, kind: str, gains) -> None:
        """Invalid where law `kind` started afresh with `gains` (a new one, or a reset) would
        hold an adaptive gain above the live safety.gain_max: the gain bound would trip it on
        its first tick, as the config's own check refuses at start."""
        if self.sup is None:
            return
        peak, gmax = controllers.law(kind).make(gains, self.model, self.period_s).peak_gain(), \
            self.sup.cfg.gain_max
        if peak > gmax:  # NaN (no adaptive gains) passes
            raise Invalid(f"{method}: {kind}'s initial adaptive gains (peak {peak:g}) exceed "
                          f"safety.gain_max ({gmax:g}): the gain bound would trip on the first "
                          f"tick; lower beta0 / kappa0",
                          [{"field": "gains", "message": f"initial gains above {gmax:g}"}])

    def gains_for(self, method: str, kind: str, changes: dict):
        """The gains law `kind` would run with after `changes`, validated by its model."""
        law = controllers.law(kind)
        ctrl = self.laws.get(kind)
        base = ctrl.gains if ctrl is not None else self.cfg.controller.table(kind)
        if not changes:
            return base
        try:
            g = law.gains_with(base, changes)
            if law.check is not None:
                law.check(g, self.n)
        except ValueError as exc:  # pydantic's ValidationError is one
            raise invalid(method, exc, changes, ("gains",)) from None
        return g

    def resume_now(self, t: float) -> None:
        self._resume_pending = False
        if self._held_from == "manual" and self._manual is not None:
            self.open_loop(self._manual)
            self.mode = "manual"
        else:
            self.close_loop(t, self.cfg.api.blend_s)

    def _resume_poll(self, t: float) -> None:
        if not self._resume_pending or self.mode != "hold":
            return
        if self.sup is None or self.sup.state == "running":
            self.resume_now(t)
            self.loop.event(t, "info", "resumed", f"back to {self.mode} after hold: the "
                            f"supervisor runs")
            self.note_phase(t)
        else:
            self._at(t + self.period_s, self._resume_poll)

    # ---- read by the endpoint's thread ---------------------------------------------------

    def status(self) -> dict[str, Any]:
        """What `status` answers, from what the loop published (no tick waits for it)."""
        loop, res, rec = self.loop, self.loop.result, self.tap.last
        ctrl = self.laws[self.kind]
        sup = self.sup
        lat = res.lateness
        t = rec[2] if rec else 0.0
        phase = self.phase(t)
        return {
            "state": ("stopping" if loop.stop_requested else "running" if rec else "starting"),
            "mode": self.mode,
            "phase": phase,
            "t": t,
            "controller": {"kind": self.kind, "active": phase["name"] == "closed_loop",
                           "kinds": list(controllers.tracking()),
                           "blending": isinstance(self.law.controller, Blend),
                           "gains": ctrl.gains.model_dump(mode="json"), "state": ctrl.state()},
            "references": [{"tank": i + 1, **r} for i, r in enumerate(self.references)],
            "sample": self.sample(rec) if rec else None,
            "supervisor": (None if sup is None else {"state": sup.state, "cause": sup.cause,
                                                     "trips": sup.trips}),
            "loop": {"rate_hz": 1.0 / self.period_s, "clock": self.cfg.loop.clock,
                     "ticks": self.ticks(rec), "late_ticks": res.late_ticks,
                     "skipped_ticks": res.skipped_ticks,
                     "lateness_us": lat.summary()},
            "commands": {"applied": self.applied, "rejected": self.rejected,
                         "queued": len(self.inbox)},
            "log": self.log.location if self.log is not None else None,
            "log_dropped": self.log_dropped(),
            "run": self.cfg.run.shown(),  # [run]: operator, rig, purpose, tags, note if set
            "endpoint": self.endpoint,
            "page": self.page_url,
        }

    def log_dropped(self) -> dict[str, int] | None:
        """What the log's full queue has dropped so far (two ints the sink's threads count; a
        read may lag one count): an operator sees the log losing data while the run goes on."""
        lg = self.log
        return None if lg is None else {"samples": lg.dropped, "events": lg.dropped_events}

    def keep_recent(self) -> None:
        """The newest record's plotted fields into the history (the endpoint's thread, at
        HISTORY_HZ: nothing on the tick)."""
        rec = self.tap.last
        if rec is not None and rec is not self._kept:
            self._kept = rec
            self.history.append(self._pick(rec))

    def recent(self, seconds: float) -> dict[str, Any]:
        """The history's last `seconds` of rig time, a column per plotted field (NaN: None),
        to 4 decimals and thinned to RECENT_ROWS: its encoding holds the GIL (in the tick's
        slack, gate.TickGate), and short numbers encode fast."""
        rows = list(self.history)
        if rows:
            t_end = rows[-1][0]
            rows = [r for r in rows if r[0] >= t_end - seconds]
            step = -(-len(rows) // RECENT_ROWS)  # the reply is encoded holding the GIL
            rows = rows[::-1][::step][::-1]  # every step-th, the newest kept
        cols = zip(*rows) if rows else [()] * len(self.plotted)
        return {"fields": self.plotted, "hz": HISTORY_HZ,
                "columns": {k: [round(v, 4) if v - v == 0.0 else None for v in col]
                            for k, col in zip(self.plotted, cols)}}

    def ticks(self, rec: tuple | None) -> int:
        """Ticks so far: the last record's seq + 1 (the loop counts in a local until the end)."""
        return max(rec[0] + 1, self.loop.result.ticks) if rec else self.loop.result.ticks

    def sample(self, rec: tuple) -> dict[str, Any]:
        """A record by field name, NaN and infinities as None (JSON has neither)."""
        return {k: (None if isinstance(v, float) and not -math.inf < v < math.inf else v)
                for k, v in zip(self.fields, rec)}

    def summary(self) -> dict[str, Any]:
        """The run summary so far (issue 13: `summary` on the API, SIGUSR2 on stderr)."""
        rec = self.tap.last
        return so_far(self.cfg, self.loop.result, rec[2] if rec else 0.0, self.ticks(rec),
                      time.monotonic() - self.wall0)


# ---- the commands: check everything, then commit (a refusal changes nothing) -------------

def _set_reference(c: Controls, p, t: float, by: str) -> dict:
    i = p.tank - 1
    if i >= c.n:
        raise Invalid(f"set_reference: tank: the rig runs {c.n} tank(s), got {p.tank}",
                      [{"field": "tank", "message": f"at most {c.n}"}])
    lo, hi = c.cfg.safety.level_range()
    try:
        within(p.signal, lo, hi, "the levels a reference may ask for (safety y_min to "
               "level_high)")
    except At as exc:
        raise invalid("set_reference", exc, {}, ("signal",)) from None
    if p.at_s is not None and p.at_s > t:
        c._at(p.at_s, lambda tt: (c.reference(i, p, tt), c.loop.event(
            tt, "info", "reference_set", f"tank {p.tank}: the change asked at {t:.3f} s")))
        return {"tank": p.tank, "effective_s": p.at_s}
    c.reference(i, p, t)
    out: dict[str, Any] = {"tank": p.tank, "effective_s": t}
    if i in c._deferred:  # the loop is open: a ramp now would close it on a step
        ph = c.phase(t)
        when = (f"at {ph['until_s']:g} s" if ph["until_s"] is not None else
                {"manual": "on auto", "hold": "on resume"}.get(ph["name"], "if it does"))
        out["ramp"] = (f"held at {c._deferred[i][1]:.2f} cm; the ramp starts from the tank's "
                       f"level when the loop closes ({when})")
    return out


def _set_gains(c: Controls, p, t: float, by: str) -> dict:
    g = c.gains_for("set_gains", c.kind, p.gains)
    if p.reset:
        c.starts_below_gain_max("set_gains", c.kind, g)
    ctrl = c.laws[c.kind]
    ctrl.set_gains(g)
    if p.reset:
        ctrl.reset()
    return {"kind": c.kind, "gains": g.model_dump(mode="json"), "state": ctrl.state()}


def _switch_controller(c: Controls, p, t: float, by: str) -> dict:
    g = c.gains_for("switch_controller", p.kind, p.gains)
    if p.reset or p.kind not in c.laws:
        c.starts_below_gain_max("switch_controller", p.kind, g)
    ctrl = c.instance(p.kind, g, p.reset)
    c.laws[p.kind], c.kind = ctrl, p.kind
    blend = c.cfg.api.blend_s if p.blend_s is None else p.blend_s
    if c.mode == "auto":
        c.take_over(ctrl, t, blend)
    return {"kind": p.kind, "active": c.phase(t)["name"] == "closed_loop", "blend_s": blend,
            "state": ctrl.state()}


def _manual(c: Controls, p, t: float, by: str) -> dict:
    u = list(p.u) * c.n if len(p.u) == 1 else list(p.u)  # one value: every pump
    if len(u) != c.n:
        raise Invalid(f"manual: u: the rig runs {c.n} pump(s): give one value for all, or "
                      f"one per pump; got {len(u)}",
                      [{"field": "u", "message": f"1 or {c.n} value(s)"}])
    applied, clamped = _pump_range(c, u)
    c._manual = ManualPumps([shifted(build_signal(s), t) for s in u])
    if clamped:
        c.loop.event(t, "warning", "manual_clamped", f"by {by}: " + "; ".join(
            f"pump {k['pump']} asked {_volts(k['asked'])}, gets {_volts(k['applied'])} "
            f"(the pump range {k['range'][0]:g} to {k['range'][1]:g} V)" for k in clamped))
    out = {"u": applied, **({"clamped": clamped} if clamped else {})}
    if c.mode == "hold":
        c._held_from = "manual"  # resume returns to these voltages
        return {"mode": "hold", "after_resume": "manual", **out}
    c.open_loop(c._manual)
    c.mode = "manual"
    return {"mode": "manual", **out}


def _pump_range(c: Controls, u: list) -> tuple[list, list[dict]]:
    """What each pump gets of u: a number within the range the pumps are driven in (the law's
    limits, narrowed by the supervisor's u_min/u_max), else clamped to it (ControlLaw.step and
    the supervisor's filter do so on the tick); a signal as given, its reach outside the range
    said. Returns (applied, [{pump, asked, applied, range}] for each one clamped)."""
    lim = c.law.limits
    applied, clamped = [], []
    for i, s in enumerate(u):
        lo, hi = lim.u_min[i], lim.u_max[i]
        if c.sup is not None:
            slo, shi = c.cfg.safety.pump_range(lo, hi)
            lo, hi = max(lo, slo), min(hi, shi)
        a, b = (s, s) if isinstance(s, float) else s.span()
        got = (min(max(a, lo), hi), min(max(b, lo), hi))
        applied.append(got[0] if isinstance(s, float) else s.model_dump(mode="json"))
        if got != (a, b):
            clamped.append({"pump": i + 1, "asked": a if a == b else [a, b],
                            "applied": got[0] if a == b else list(got), "range": [lo, hi]})
    return applied, clamped


def _volts(v: float | list) -> str:
    return f"{v:g} V" if isinstance(v, float) else f"{v[0]:g} to {v[1]:g} V"


def _auto(c: Controls, p, t: float, by: str) -> dict:
    if c.mode == "hold":
        raise Invalid("auto: the pumps are held: resume first")
    if c.mode == "manual":
        c.close_loop(t, c.cfg.api.blend_s)
    return {"mode": "auto", "kind": c.kind}


def _hold(c: Controls, p, t: float, by: str) -> dict:
    if c.mode != "hold":
        c._held_from = c.mode
    c._resume_pending = False
    c.open_loop(ManualPumps([Constant(0.0)] * c.n))
    c.mode = "hold"
    return {"mode": "hold"}


def _resume(c: Controls, p, t: float, by: str) -> dict:
    if c.mode != "hold":
        raise Invalid(f"resume: not held (mode {c.mode})")
    if c.sup is None or c.sup.state == "running":
        c.resume_now(t)
        return {"mode": c.mode, "resumed": True}
    c._resume_pending = True
    c._at(t + c.period_s, c._resume_poll)
    return {"mode": "hold", "resumed": False, "waiting_for": f"supervisor {c.sup.state}"}


def _stop(c: Controls, p, t: float, by: str) -> dict:
    c.loop.request_stop(f"rigd ctl stop from {by}{': ' + p.reason if p.reason else ''}")
    return {"stopping": True}


def _mark(c: Controls, p, t: float, by: str) -> dict:
    return {"note": p.note}


def _retune(c: Controls, p, t: float, by: str) -> dict:
    return p.apply(c, t)  # prepared off the loop (rigd.service.reload.Retune)


def _notice(c: Controls, p: tuple[str, str, str], t: float, by: str) -> None:
    c.loop.event(t, *p)


# queued by rigd itself (Controls.internal, Controls.notice), never by a client
INTERNAL = frozenset({"retune", "notice"})
APPLY: dict[str, Callable[[Controls, Any, float, str], dict | None]] = {
    "set_reference": _set_reference, "set_gains": _set_gains,
    "switch_controller": _switch_controller, "manual": _manual, "auto": _auto, "hold": _hold,
    "resume": _resume, "stop": _stop, "mark": _mark, "retune": _retune, "notice": _notice,
}

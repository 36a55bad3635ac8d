"""The run summary: one dict (the --json object) and its table, paste-able into a report."""

from __future__ import annotations

import re
from typing import Any

from .config import Config
from .runtime.loop import RunResult
from .config.run_meta import line as run_line


PHASES = {"open loop": "open_loop", "closed loop": "closed_loop", "manual": "manual",
          "hold": "hold"}


def timeline(cfg: Config, events, t_end: float) -> list[dict[str, Any]]:
    """The phases of the run and the law of each, from its `phase` events (rigd.api.commands
    .phase_text); a run without any (no command path) from its config: [open_loop] until
    until_s, then the configured law."""
    out: list[dict[str, Any]] = []
    for e in events:
        if e.code != "phase":
            continue
        name = next((v for k, v in PHASES.items() if e.message.startswith(k)), None)
        law = re.search(r"\blaw (\S+)", e.message)
        if name is None or law is None:
            continue
        if out and out[-1]["from_s"] == e.t:
            out.pop()  # a change within one tick: the tick's last word
        out.append({"phase": name, "law": law.group(1), "from_s": e.t})
    if out:
        out[0]["from_s"] = 0.0  # the first tick's phase is the run's from its start
    else:
        until, kind = cfg.open_loop.until_s, cfg.controller.kind
        out = [{"phase": "open_loop", "law": kind, "from_s": 0.0}] if until > 0.0 else []
        if until < t_end:
            out.append({"phase": "closed_loop", "law": kind, "from_s": until})
    if not out:  # no tick ran (a start-up that failed)
        return out
    for a, b in zip(out, out[1:] + [{"from_s": max(t_end, out[-1]["from_s"])}]):
        a["to_s"] = b["from_s"]
    return out


def summarise(cfg: Config, res: RunResult) -> dict[str, Any]:
    return {
        "run": cfg.run.shown(),  # [run]: operator, rig, purpose, tags, note (the set ones)
        "controller": cfg.controller.kind,
        "laws": timeline(cfg, res.events, res.rig_time_s),
        "ticks": res.ticks,
        "late_ticks": res.late_ticks,
        "skipped_ticks": res.skipped_ticks,
        "lateness_us": res.lateness.stats(),
        "compute_us": res.compute.stats(),
        "phases_us": {name: h.stats() for name, h in res.phases.items()},
        "rt": res.rt,
        "tick_modules": res.tick_modules,  # the run's, not this process's (replay: none)
        "tanks": [{"tank": i + 1, **s.result()} for i, s in enumerate(res.tanks)],
        "rate_hz": cfg.loop.rate_hz,
        "clock": cfg.loop.clock,
        "rig_time_s": res.rig_time_s,
        "wall_time_s": res.wall_time_s,
        "ticks_per_s": res.ticks / res.wall_time_s if res.wall_time_s > 0 else 0.0,
        "cpu_s": res.cpu_s,
        "cpu_pct": 100.0 * res.cpu_s / res.wall_time_s if res.wall_time_s > 0 else 0.0,
        "ss_window_s": list(cfg.metrics.window_s),
        "norm_sample_s": cfg.metrics.sample_s,
        "stop_reason": res.stop_reason,
        "exit_code": res.exit_code,
        "events": [{"t": e.t, "severity": e.severity, "code": e.code, "message": e.message}
                   for e in list(res.events)],
        "events_omitted": getattr(res.events, "omitted", 0),  # past rigd.runtime.events' bound
        "commands_omitted": getattr(res.events, "omitted_commands", 0),  # of those, cmd_*
        "log_dropped": dict(res.log_dropped),  # lost to the log's full queue, counted
        "log": res.log,  # where the MCAP log is (a file, or a split log's directory), or None
    }


def so_far(cfg: Config, res: RunResult, t: float, ticks: int, wall_s: float) -> dict[str, Any]:
    """The summary of a run still going (the API's `summary`, SIGUSR2): what the loop has
    folded into its figures up to rig time t (timing figures lag by at most one block of
    ticks); `ticks`: the ticks so far (the loop counts in a local until its end)."""
    import time
    from dataclasses import replace

    now = replace(res, rig_time_s=t, ticks=ticks, wall_time_s=wall_s,
                  cpu_s=time.process_time(), stop_reason=f"running (t = {t:.1f} s)")
    return summarise(cfg, now)


def render(s: dict[str, Any]) -> str:
    w0, w1 = s["ss_window_s"]
    lines = [
        f"rigd run: {_laws(s)}, {s['rate_hz']:g} Hz {s['clock']} clock, "
        f"{s['rig_time_s']:.2f} s rig time in {s['wall_time_s']:.2f} s wall "
        f"({s['ticks_per_s']:,.0f} ticks/s): {s['stop_reason']}",
        *([f"every metric below over rig time {w0:g}-{w1:g} s alone (--window)"]
          if s.get("window_s") else []),
        *filter(None, [run_line(s.get("run") or {})]),  # [run], when any of it is set
        "",
        f"| tank | ss_eRMS [cm] ({w0:g}-{w1:g} s) | ‖u‖2 @{s['norm_sample_s']:g} s | "
        f"max abs(u) [V] | TV(u) @{s['norm_sample_s']:g} s | TV(u) @loop | sqrt(int u^2 dt) |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in s["tanks"]:
        lines.append(f"| {t['tank']} | {t['ss_erms']:.4f} | {t['u_norm2']:.4f} | "
                     f"{t['u_max']:.4f} | {t['u_tv']:.2f} | {t['u_tv_rate']:.2f} | "
                     f"{t['u_energy']:.3f} |")
    lat, comp = s["lateness_us"], s["compute_us"]
    lines += [
        "",
        f"loop: {s['ticks']} ticks, {s['late_ticks']} late, {s['skipped_ticks']} skipped; "
        f"lateness p50/p99/p99.9/max {lat['p50']:.1f}/{lat['p99']:.1f}/{lat['p999']:.1f}/"
        f"{lat['max']:.1f} us; tick compute p50/p99/max {comp['p50']:.1f}/{comp['p99']:.1f}/"
        f"{comp['max']:.1f} us; CPU {s.get('cpu_pct', 0.0):.1f} % of a core",
        "phases p50/p99/p99.9/max [us]: " + "; ".join(
            f"{name} {p['p50']:.1f}/{p['p99']:.1f}/{p['p999']:.1f}/{p['max']:.1f}"
            for name, p in s.get("phases_us", {}).items()),
        "lateness histogram [us]: " + _bins(lat["histogram"]),
        "real-time settings: " + _rt(s.get("rt", {})),
        _build(s.get("tick_modules")),
    ]
    cmds = [e for e in s["events"] if e["code"].startswith("cmd_")]
    applied = len(cmds) + s.get("commands_omitted", 0)
    if applied:  # live and scheduled commands (rigd.api), as applied
        lines.append(f"commands: {applied} applied")
        lines += [f"  {e['t']:10.3f} s {e['code'][4:]} {e['message']}" for e in cmds[:50]]
        if applied > 50:
            lines.append(f"  ... {applied - 50} more (rigd replay --json lists every event)")
    warn = [e for e in s["events"] if e["severity"] != "info"]
    if s.get("log"):
        lines.append(f"log: {s['log']}")
    lost = s.get("log_dropped") or {}
    if lost.get("samples") or lost.get("events"):
        lines.append(f"log: {lost['samples']} samples and {lost['events']} events dropped to "
                     f"a full queue (counted; the log says where)")
    if s.get("events_omitted"):
        where = ("the log has them all" if not lost.get("events") else
                 f"the log has all but the {lost['events']} dropped")
        lines.append(f"events: {s['events_omitted']} not kept in memory ({where})")
    if warn:
        lines.append(f"events: {len(s['events'])} ({len(warn)} warnings/errors), last: "
                     f"[{warn[-1]['severity']}] {warn[-1]['code']}: {warn[-1]['message']}")
    from .console import shown_lines

    return shown_lines("\n".join(lines))  # event texts and the stop reason came from outside


def _laws(s: dict[str, Any]) -> str:
    """The laws that ran and when ("open loop 0-40 s, ablsmc 40-120 s, pi 120-600 s"); one
    law that ran the whole run is its name alone."""
    laws = s.get("laws") or []
    if len(laws) == 1 and laws[0]["phase"] == "closed_loop":
        return laws[0]["law"]
    if not laws:
        return s["controller"]
    parts, prev = [], None
    for p in laws:
        what = p["law"] if p["phase"] == "closed_loop" else p["phase"].replace("_", " ")
        if prev is not None and p["phase"] == prev["phase"] != "closed_loop" \
                and p["law"] != prev["law"]:  # a switch while the law does not act yet
            what += f" ({p['law']} next)"
        parts.append(f"{what} {p['from_s']:.1f}-{p['to_s']:.1f} s")
        prev = p
    return ", ".join(parts)


def _bins(h: dict) -> str:
    """Non-empty bins of a coarse histogram as `<edge: count`, the open last bin as `>=edge`."""
    edges, counts = h["edges_us"], h["counts"]
    out = [f"<{edges[i]:g}: {c}" if i < len(edges) else f">={edges[-1]:g}: {c}"
           for i, c in enumerate(counts) if c]
    return ", ".join(out) or "(empty)"


def to_json(obj: Any) -> str:
    """Strict JSON: NaN/inf (e.g. ss_eRMS of a run shorter than its window) become null."""
    import json
    import math

    def clean(v):
        if isinstance(v, float):
            return v if math.isfinite(v) else None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(obj), allow_nan=False)


def _build(st: dict | None) -> str:
    if not st:
        return "tick modules: not recorded"
    why = " (RIGD_PURE)" if st["pure_forced"] else ""
    return f"tick modules: {st['compiled']} compiled, {st['source']} from source{why}"


def _rt(rt: dict) -> str:
    """What rigd.runtime.rt applied, and what the chosen-moment collections cost."""
    out = ", ".join(f"{k} {v}" for k, v in rt.get("applied", {}).items()) or "none"
    gc = rt.get("gc")
    if gc:
        out += f"; {gc['collections']} gc collections in slack, max {gc['max_us']:.0f} us"
    return out

"""The run summary: one dict (the --json object) and its table, paste-able into a report."""

from __future__ import annotations

from typing import Any

from .config import Config
from .loop import RunResult


def summarise(cfg: Config, res: RunResult) -> dict[str, Any]:
    return {
        "controller": cfg.controller.kind,
        "ticks": res.ticks,
        "late_ticks": res.late_ticks,
        "skipped_ticks": res.skipped_ticks,
        "lateness_us": res.lateness.summary(),
        "compute_us": res.compute.summary(),
        "tanks": [{"tank": i + 1, **s.result()} for i, s in enumerate(res.tanks)],
        "rate_hz": cfg.loop.rate_hz,
        "clock": cfg.loop.clock,
        "rig_time_s": res.rig_time_s,
        "wall_time_s": res.wall_time_s,
        "ticks_per_s": res.ticks / res.wall_time_s if res.wall_time_s > 0 else 0.0,
        "ss_window_s": list(cfg.metrics.window_s),
        "norm_sample_s": cfg.metrics.sample_s,
        "stop_reason": res.stop_reason,
        "exit_code": res.exit_code,
        "events": [{"t": e.t, "severity": e.severity, "code": e.code, "message": e.message}
                   for e in res.events],
    }


def render(s: dict[str, Any]) -> str:
    w0, w1 = s["ss_window_s"]
    lines = [
        f"rigd run: {s['controller']}, {s['rate_hz']:g} Hz {s['clock']} clock, "
        f"{s['rig_time_s']:.2f} s rig time in {s['wall_time_s']:.2f} s wall "
        f"({s['ticks_per_s']:,.0f} ticks/s): {s['stop_reason']}",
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
        f"{comp['max']:.1f} us",
    ]
    warn = [e for e in s["events"] if e["severity"] != "info"]
    if warn:
        lines.append(f"events: {len(s['events'])} ({len(warn)} warnings/errors), last: "
                     f"[{warn[-1]['severity']}] {warn[-1]['code']}: {warn[-1]['message']}")
    return "\n".join(lines)

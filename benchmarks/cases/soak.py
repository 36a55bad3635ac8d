"""Soak benchmark: a simulated day at 100 Hz (8.64 M ticks) on the virtual clock through the
full daemon path (sim driver with faults, supervisor, MCAP log), with a sensor fault every
10 minutes that the supervisor holds through and recovers from (policy "hold").

Prints: resident memory (current and peak) at the start and the end, ticks lost, log
completeness read back from the MCAP file, trips and recoveries, and the throughput against a
baseline run of the same scenario without supervisor or faults, as ratios.

    .venv/bin/python -m benchmarks soak                 # the day (minutes)
    .venv/bin/python -m benchmarks soak --hours 0.5     # a quick look
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

RATE_HZ = 100.0
KINDS = [  # (target, fault parameters): transient sensor faults the hold policy rides out
    ("sensor1", 'kind="off"'), ("sensor2", 'kind="garbage"'),
    ("sensor1", 'kind="wrong", bias=4.0'), ("sensor2", 'kind="slow", rate_hz=2.0'),
    ("sensor1", 'kind="delayed", delay_s=0.5'),
    ("sensor2", 'kind="intermittent", period_s=1.0, duty=0.5'),
    ("sensor1", 'kind="stuck", value=14.0'),
]


def rss_mib() -> tuple[float, float]:
    """(current, peak) resident set size of this process [MiB]."""
    cur = peak = 0.0
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            cur = int(line.split()[1]) / 1024
        elif line.startswith("VmHWM:"):
            peak = int(line.split()[1]) / 1024
    return cur, peak


def config(hours: float, log: Path, faults: bool):
    from rigd.config import load

    dur = hours * 3600.0
    sets = [f"rig.duration_s={dur}", f"loop.rate_hz={RATE_HZ}", "loop.clock=virtual",
            "open_loop.until_s=0", "model.x0=[10.0, 5.0]", "driver.tanks=[{h0=10.0}, {h0=5.0}]",
            'reference.tank1={kind="sine", offset=10.0, amplitude=3.0, omega=0.005}',
            'reference.tank2={kind="constant", value=5.0}', f'log.path="{log}"',
            "loop.progress_s=5"]
    if faults:
        entries = []
        t = 300.0
        i = 0
        while t < dur - 60.0:
            target, params = KINDS[i % len(KINDS)]
            entries.append(f'{{target="{target}", {params}, at_s={t}, for_s=5.0}}')
            t += 600.0
            i += 1
        sets += ["safety.policy=hold", f"driver.faults=[{', '.join(entries)}]"]
    else:
        sets += ["safety.enabled=false"]
    return load(None, sets), (len(entries) if faults else 0)


def run(hours: float, log: Path, faults: bool, samples: list) -> tuple:
    from rigd.run import execute

    cfg, n_faults = config(hours, log, faults)

    def progress(t, total, res):  # every 5 s of wall time: memory over rig time
        samples.append((t, *rss_mib()))
        if len(samples) % 12 == 1:
            cur, peak = samples[-1][1:]
            print(f"soak: t = {t / 3600:6.2f} h of {total / 3600:g} h, {res.ticks:>9,d} ticks, "
                  f"RSS {cur:.1f} MiB (peak {peak:.1f})", file=sys.stderr, flush=True)

    w0 = time.monotonic()
    loop, res = execute(cfg, progress=progress, handle_signals=False)
    if res.stop_reason == "stopped by SIGINT":  # the loop ended the run on Ctrl-C: so does the case
        raise KeyboardInterrupt
    return cfg, n_faults, res, time.monotonic() - w0


def completeness(log: Path) -> tuple[int, bool, dict]:
    """(samples, seq contiguous, channel counts) read back from the MCAP file."""
    from benchmarks.mcap_counts import counts as topic_counts
    from rigd.logs.parts import read_log

    n = topic_counts(log)
    counts = {"/rig/sample": n.get("/rig/sample", 0), "/rig/event": n.get("/rig/event", 0)}
    lg = read_log(log)
    seq = lg.samples["seq"]
    ok = bool(len(seq) and seq[0] == 0 and (seq[1:] - seq[:-1] == 1).all())
    return len(seq), ok, counts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=24.0, help="rig time to soak (24 = a day)")
    ap.add_argument("--baseline-hours", type=float, default=1.0,
                    help="rig time of the baseline run (no supervisor, no faults)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="rigd-soak-") as d:
        soak_samples: list = []
        rss0 = rss_mib()
        log = Path(d) / "soak.mcap"
        cfg, n_faults, res, wall = run(a.hours, log, True, soak_samples)
        rss1 = rss_mib()
        size = log.stat().st_size
        logged, contiguous, counts = completeness(log)
        log.unlink()
        _, _, bres, bwall = run(a.baseline_hours, Path(d) / "base.mcap", False, [])
    expected = int(round(cfg.rig.duration_s * RATE_HZ)) + 1
    codes = [e.code for e in res.events]
    early = [s for s in soak_samples if s[0] >= 600.0][:1] or soak_samples[:1]
    t_e, cur_e, peak_e = early[0] if early else (0.0, *rss0)
    print(f"\n## soak: {a.hours:g} h of rig time at {RATE_HZ:g} Hz on the virtual clock "
          f"(sim + faults + supervisor + MCAP log)\n")
    print("| figure | value |\n|---|---|")
    print(f"| ticks expected / run / lost | {expected:,} / {res.ticks:,} / "
          f"{expected - res.ticks:,} |")
    print(f"| skipped ticks (overrun policy) | {res.skipped_ticks} |")
    print(f"| samples in the MCAP log (read back) | {logged:,} ({100 * logged / res.ticks:.4f} "
          f"%), seq contiguous: {contiguous} |")
    print(f"| /rig/sample, /rig/event messages (mcap summary) | "
          f"{counts.get('/rig/sample', 0):,}, {counts.get('/rig/event', 0):,} |")
    print(f"| log size | {size / 2**20:.1f} MiB ({size / max(logged, 1):.1f} B/sample) |")
    print(f"| faults injected / trips / recoveries | {n_faults} / "
          f"{codes.count('state_tripped')} / {max(codes.count('state_running') - 1, 0)} |")
    print(f"| exit code, stop reason | {res.exit_code}, {res.stop_reason} |")
    print(f"| RSS at start (before the run) | {rss0[0]:.1f} MiB (peak {rss0[1]:.1f}) |")
    print(f"| RSS at t = {t_e / 60:.0f} min | {cur_e:.1f} MiB (peak {peak_e:.1f}) |")
    print(f"| RSS at the end | {rss1[0]:.1f} MiB (peak {rss1[1]:.1f}) |")
    print(f"| RSS end / {t_e / 60:.0f} min (flat = 1.00) | {rss1[0] / cur_e:.3f} |")
    marks = [next((x for x in soak_samples if x[0] >= h * 3600.0), None)
             for h in range(1, int(a.hours) + 1, max(1, int(a.hours) // 6))]
    if any(marks):
        print("| RSS over the run [MiB] | " + ", ".join(
            f"{m[0] / 3600:.0f} h: {m[1]:.1f}" for m in marks if m) + " |")
    print(f"| throughput soak / baseline (no supervisor, no faults, {a.baseline_hours:g} h) | "
          f"{res.ticks / wall:,.0f} / {bres.ticks / bwall:,.0f} ticks/s = "
          f"{(res.ticks / wall) / (bres.ticks / bwall):.2f} |")
    print(f"| wall time | {wall:.0f} s |")
    print(f"| ru_maxrss, after reading the whole log back with numpy | "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.1f} MiB |")
    return 0

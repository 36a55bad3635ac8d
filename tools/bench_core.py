"""Core benchmark (issue 2): offline speed of the Table 3 scenario through rigd's full loop, and
the per-tick cost of DO + ABLSMC. Prints figures, targets and ratios; asserts nothing.

    .venv/bin/python tools/bench_core.py

Baseline, in the same run: the bare plant + control-law calls with no loop around them
(what the loop machinery -- clock, safety supervisor, metrics, timing -- costs on top of the
numerics).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rigd import build  # noqa: E402
from rigd.config import load  # noqa: E402
from rigd.run import execute  # noqa: E402

TABLE3 = ROOT / "config" / "paper-table3.toml"


def full_loop(kind: str, log: bool) -> float:
    """The daemon's loop as `rigd --config config/paper-table3.toml` runs it (safety on),
    with or without the MCAP log (written to a temp dir)."""
    import tempfile

    tmp = tempfile.mkdtemp()
    cfg = load(TABLE3, [f"controller.kind={kind}", f"log.enabled={str(log).lower()}",
                        f'log.dir="{tmp}"'])
    t0 = time.perf_counter()
    _, res = execute(cfg, progress=False, handle_signals=False)
    rate = res.ticks / (time.perf_counter() - t0)
    import shutil

    shutil.rmtree(tmp, ignore_errors=True)
    return rate


def bare_calls(kind: str) -> float:
    cfg = load(TABLE3, [f"controller.kind={kind}"])
    drv, law, ref = build.driver(cfg), build.law(cfg), build.references(cfg)[0]
    drv.open()
    n, dt = int(cfg.rig.duration_s * cfg.loop.rate_hz) + 1, 1.0 / cfg.loop.rate_hz
    t0 = time.perf_counter()
    for k in range(n):
        t = k * dt
        y = drv.read(t).levels
        r, rd = ref(t)
        drv.write(t, law.step(t, dt if k else 0.0, y, [r], [rd]))
    return n / (time.perf_counter() - t0)


def law_step_us(kind: str, n: int = 100_000) -> float:
    """Median cost of one ControlLaw.step (model (74) + DO + law + saturation), in us."""
    cfg = load(TABLE3, [f"controller.kind={kind}"])
    law = build.law(cfg)
    ns = time.perf_counter_ns
    samples = []
    y = [0.0]
    for k in range(n):
        t = k * 1e-3
        a = ns()
        u = law.step(t, 1e-3 if k else 0.0, y, [10.0], [0.0])
        samples.append(ns() - a)
        y = [0.999 * y[0] + 1e-3 * u[0]]
    return statistics.median(samples) / 1e3


def main() -> int:
    print("rigd core benchmark: Table 3 scenario (1 tank, 1 kHz, 150 s = 150,001 ticks), "
          "virtual clock\n")
    print("| controller | full loop, no log, ticks/s | full loop + MCAP, ticks/s | bare calls "
          "ticks/s | loop/bare | no log vs 50k target | law.step median us | vs 15 us target |")
    print("|---|---|---|---|---|---|---|---|")
    for kind in ("ablsmc", "asmc", "dobsmc35", "dobsmc36", "ndosmc"):
        full, logged = full_loop(kind, False), full_loop(kind, True)
        bare, step = bare_calls(kind), law_step_us(kind)
        print(f"| {kind} | {full:,.0f} | {logged:,.0f} | {bare:,.0f} | {full / bare:.2f} | "
              f"{full / 50e3:.2f}x | {step:.2f} | {15.0 / step:.1f}x under |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What the safety supervisor costs on the control tick, beside the control law it guards.

    .venv/bin/python -m benchmarks safety

Times check() + command() for two tanks on realistic samples (a moving level, the default
[safety]), and ControlLaw.step (DO + ABLSMC + saturation) on the same samples as the baseline;
prints us per tick (best of 5 rounds) and the ratio.
"""

from __future__ import annotations

import argparse
import time

N = 100_000
DT = 0.01


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args(argv)
    from rigd import build
    from rigd.config import load
    from rigd.drivers.base import Reading

    cfg = load(None, ["open_loop.until_s=0"])
    readings = [Reading(k * DT, [10.0 + 1e-3 * (k % 97), 5.0 - 1e-3 * (k % 89)])
                for k in range(N)]
    yr, yrd = [10.0, 5.0], [0.0, 0.0]

    def law_round() -> float:
        law = build.law(cfg)
        t0 = time.perf_counter()
        for r in readings:
            law.step(r.t, DT, r.levels, yr, yrd)
        return (time.perf_counter() - t0) / N * 1e6

    def sup_round() -> float:
        law = build.law(cfg)
        sup = build.supervisor(cfg, law)
        u = [3.0, 2.0]
        t0 = time.perf_counter()
        for r in readings:
            if sup.check(r.t, 0, r):
                sup.command(r.t, DT, u)
        dt = (time.perf_counter() - t0) / N * 1e6
        assert sup.state == "running", sup.cause
        return dt

    law_us = min(law_round() for _ in range(5))
    sup_us = min(sup_round() for _ in range(5))
    print("| per tick, 2 tanks | us |\n|---|---|")
    print(f"| supervisor check + command | {sup_us:.2f} |")
    print(f"| baseline: ControlLaw.step (DO + ABLSMC + saturation) | {law_us:.2f} |")
    print(f"| ratio supervisor / law | {sup_us / law_us:.2f} |")
    return 0

"""What validating a config costs: strict (rigd's models) beside the same models run lax, per
shipped config, and a whole `rigd.config.load` (file, TOML, validation).

    .venv/bin/python -m benchmarks config

It runs once per run, but studies will load thousands of configs; strict must not cost more
than lax. Prints us per config (best of 5 rounds of 500) and the ratio strict / lax.
"""

from __future__ import annotations

import argparse
import time
import tomllib

from benchmarks import ROOT

N = 500
LAB = {"driver": {"host": "127.0.0.1"}}  # the lab template's one blank
FILL = {"lab.toml": LAB, "lab-step.toml": LAB, "lab-identify.toml": LAB}  # and what extends it


def best_us(*fns) -> list[float]:
    """Best us per call of each fn over 5 rounds, the fns interleaved within each round (so a
    load on the machine hits them alike)."""
    best = [float("inf")] * len(fns)
    for _ in range(5):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            for _ in range(N):
                fn()
            best[i] = min(best[i], (time.perf_counter() - t0) / N * 1e6)
    return best


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args(argv)
    from rigd.config import Config, load
    from rigd.config.loader import flatten

    print("| config | strict [us] | lax [us] | strict / lax | load() [us] |")
    print("|---|---|---|---|---|")
    for p in sorted((ROOT / "config").glob("*.toml")):
        raw = tomllib.loads(flatten(p))  # composed with what it extends: one Config's input
        if isinstance(raw.get("driver"), dict):  # as load(): a partial [driver] is the sim's
            raw["driver"].setdefault("kind", "sim")
        for section, keys in FILL.get(p.name, {}).items():
            raw[section].update(keys)
        sets = [f'{s}.{k}="{v}"' for s, kv in FILL.get(p.name, {}).items() for k, v in kv.items()]
        strict, lax, whole = best_us(lambda: Config.model_validate(raw),
                                     lambda: Config.model_validate(raw, strict=False),
                                     lambda: load(p, sets))
        print(f"| {p.name} | {strict:.0f} | {lax:.0f} | {strict / lax:.2f} | {whole:.0f} |")
    return 0

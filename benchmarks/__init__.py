"""rigd's benchmarks: one runner, named cases (`python -m benchmarks --list`).

Each case is one module in benchmarks/cases/ with a `main(argv) -> int` and its own options
(`python -m benchmarks CASE --help`); CASES names them. The cases that put this checkout beside
another revision share benchmarks/trees.py. Run from the checkout's root with its .venv.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # the checkout the benchmarks measure

# name -> module: what `python -m benchmarks NAME` runs (imported only when it runs)
CASES = {
    "realtime": "benchmarks.cases.realtime",
    "api": "benchmarks.cases.api",
    "base": "benchmarks.cases.base",
    "burst": "benchmarks.cases.burst",
    "config": "benchmarks.cases.config",
    "drivers": "benchmarks.cases.drivers",
    "laws": "benchmarks.cases.laws",
    "rt": "benchmarks.cases.rt",
    "runs": "benchmarks.cases.runs",
    "safety": "benchmarks.cases.safety",
    "sinks": "benchmarks.cases.sinks",
    "soak": "benchmarks.cases.soak",
    "soak-service": "benchmarks.cases.soak_service",
    "split": "benchmarks.cases.split",
    "startup": "benchmarks.cases.startup",
    "study": "benchmarks.cases.study",
    "tick": "benchmarks.cases.tick",
}

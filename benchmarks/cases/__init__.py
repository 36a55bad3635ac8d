"""The benchmark cases, one module each (benchmarks.CASES names them)."""

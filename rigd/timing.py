"""Lateness statistics in O(1) memory: a log-bucket histogram (about 2 % resolution) over
0.1 us .. 100 s, so a day-long run's percentiles cost a few kilobytes."""

from __future__ import annotations

from math import log

_LO_US = 0.1
_PER_DECADE = 120
_DECADES = 9
_NB = _PER_DECADE * _DECADES + 2
_SCALE = _PER_DECADE / log(10.0)


class Histogram:
    """Counts of durations [us]; bucket 0 holds values below 0.1 us (e.g. exact zeros)."""

    __slots__ = ("counts", "n", "max_us", "total_us")

    def __init__(self) -> None:
        self.counts = [0] * _NB
        self.n = 0
        self.max_us = 0.0
        self.total_us = 0.0

    def add(self, us: float) -> None:
        self.n += 1
        self.total_us += us
        if us > self.max_us:
            self.max_us = us
        if us < _LO_US:
            self.counts[0] += 1
            return
        b = int(log(us / _LO_US) * _SCALE) + 1
        self.counts[b if b < _NB else _NB - 1] += 1

    @staticmethod
    def _upper(b: int) -> float:
        return 0.0 if b == 0 else _LO_US * 10.0 ** (b / _PER_DECADE)

    def percentile(self, q: float) -> float:
        """Upper edge of the bucket holding the q-th percentile, capped at the exact max."""
        if self.n == 0:
            return 0.0
        rank = q / 100.0 * self.n
        acc = 0
        for b, c in enumerate(self.counts):
            acc += c
            if acc >= rank and c:
                return min(self._upper(b), self.max_us)
        return self.max_us

    def summary(self) -> dict[str, float]:
        return {"p50": self.percentile(50), "p99": self.percentile(99),
                "p999": self.percentile(99.9), "max": self.max_us}

    def merge(self, other: "Histogram") -> None:
        self.counts = [a + b for a, b in zip(self.counts, other.counts)]
        self.n += other.n
        self.total_us += other.total_us
        self.max_us = max(self.max_us, other.max_us)

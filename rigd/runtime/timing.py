"""Timing statistics in O(1) memory: a log-bucket histogram (about 2 % resolution) over
0.1 us .. 100 s, so a day-long run's percentiles cost a few kilobytes; and TickTimes, which
buffers each tick's lateness and phase durations raw and folds them into histograms a block at
a time, so the tick pays a few stores instead of a log() per figure."""

from __future__ import annotations

from array import array
from math import log

import numpy as np  # with the module, so before rt's gc.freeze() (runtime/rt.py). Imported later,
# by the first fold (tick 1024) it stalled the tick 60-100 ms; by TickTimes() (in Loop.run,
# after the freeze) it left 14 k young objects for the first collection in the slack (2-5 ms).
# `rigd --help` imports no loop.

_LO_US = 0.1
_PER_DECADE = 120
_DECADES = 9
_NB = _PER_DECADE * _DECADES + 2
_SCALE = _PER_DECADE / log(10.0)


# Coarse bins of the summary's histograms [us]: 1-2-5 steps from 1 us to 1 s.
HIST_EDGES_US = (1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1e3, 2e3, 5e3, 1e4, 2e4,
                 5e4, 1e5, 2e5, 5e5, 1e6)

PHASES = ("read", "update", "write", "sink")
BLOCK = 1024  # ticks per fold of the raw timing buffer (replay folds alike: identical sums)


def _buckets(us):
    """The bucket of each duration of a numpy array [us], as add() computes it."""
    b = (np.log(np.maximum(us, _LO_US) / _LO_US) * _SCALE).astype(np.int64) + 1
    b[us < _LO_US] = 0
    return np.minimum(b, _NB - 1)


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
        return 0.0 if b == 0 else _LO_US * 10.0 ** (b / _PER_DECADE)  # bucket 1's lower: 0.1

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

    def add_ns(self, ns) -> None:
        """Add an integer numpy array of durations [ns] at once (negative values count as 0)."""
        if len(ns) == 0:
            return
        us = np.maximum(ns, 0) * 1e-3
        self.merge(len(us), float(us.sum()), float(us.max()),
                   np.bincount(_buckets(us), minlength=_NB))

    def merge(self, n: int, total_us: float, max_us: float, bucket_counts) -> None:
        """Fold in n durations given by their sum, their max and their counts per bucket."""
        self.n += n
        self.total_us += total_us
        if max_us > self.max_us:
            self.max_us = max_us
        counts = self.counts
        nz = np.flatnonzero(bucket_counts)
        for i, c in zip(nz.tolist(), bucket_counts[nz].tolist()):  # Python ints, not numpy's
            counts[i] += c

    def histogram(self) -> dict[str, list]:
        """Counts in coarse bins [previous edge, edge) [us], the last bin open-ended; each fine
        bucket goes to the bin holding its lower edge (so within 2 % of the true value)."""
        edges = list(HIST_EDGES_US)
        out = [0] * (len(edges) + 1)
        for b, c in enumerate(self.counts):
            if c:
                low = 0.0 if b == 0 else self._upper(b - 1)
                j = 0
                while j < len(edges) and low >= edges[j]:
                    j += 1
                out[j] += c
        return {"edges_us": edges, "counts": out}

    def stats(self) -> dict:
        """summary() plus the count, the mean and the coarse histogram: the JSON's figures."""
        return {**self.summary(), "n": self.n,
                "mean": self.total_us / self.n if self.n else 0.0,
                "histogram": self.histogram()}


class TickTimes:
    """Per-tick lateness, compute and phase durations [ns] in one flat int64 buffer, folded into
    Histograms every `block` ticks (numpy, ~100 us per 1024 ticks, between ticks). The loop
    writes buf[j:j+COLS] itself and calls fold(j) when j reaches `size`, and once at the end."""

    NAMES = ("lateness", "compute") + PHASES
    COLS = len(NAMES)

    def __init__(self, hist: dict[str, Histogram] | None = None, block: int = BLOCK) -> None:
        self.size = block * self.COLS
        self.buf = array("q", bytes(8 * self.size))
        self.hist = hist if hist is not None else {name: Histogram() for name in self.NAMES}

    def fold(self, j: int) -> None:
        """Fold the first j // COLS rows of the buffer into the histograms: every column at
        once, in a contiguous copy per column, so each column's sum is numpy's pairwise sum
        of that column alone, as Histogram.add_ns (replay) takes it: the same bits (a test
        holds the two equal), in a dozen numpy calls a block instead of six times as many."""
        if j <= 0:
            return
        cols = np.frombuffer(self.buf, dtype=np.int64, count=j).reshape(-1, self.COLS).T.copy()
        us = np.maximum(cols, 0) * 1e-3
        total, top = us.sum(axis=1).tolist(), us.max(axis=1).tolist()
        b = _buckets(us) + np.arange(0, self.COLS * _NB, _NB)[:, None]  # a bin range per column
        bc = np.bincount(b.ravel(), minlength=self.COLS * _NB).reshape(self.COLS, _NB)
        for c, name in enumerate(self.NAMES):
            self.hist[name].merge(cols.shape[1], total[c], top[c], bc[c])

"""Timing statistics in O(1) memory: a log-bucket histogram (about 2 % resolution) over
0.1 us .. 100 s, so a day-long run's percentiles cost a few kilobytes; and TickTimes, which
buffers each tick's lateness and phase durations raw and folds them into histograms a block at
a time, so the tick pays a few stores instead of a log() per figure.

A block's column is folded by one loop (`_column`, C when compiled: rigd/accel.py), which the
loop's TickTimes and replay's Histogram.add_ns both call: the same buckets as add() (libm's
log), and the sum in numpy's pairwise order (`_pairwise`), so the figures are those numpy gave
(a test holds them equal) without numpy's dozen calls and temporaries a block."""

from __future__ import annotations

from array import array
from math import log

import cython
from cython.cimports.libc.math import log as c_log  # math's in Python, C's when compiled

np = None  # compiled: C loops, no numpy
if not cython.compiled:  # plain Python folds with numpy's vector ops (_column_numpy): a C
    import numpy as np  # loop's 1024 logs a column, run as Python, cost ~37 us a tick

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


@cython.cfunc
@cython.boundscheck(False)
@cython.wraparound(False)
@cython.exceptval(check=False)
def _pairwise(v: cython.double[::1], lo: cython.Py_ssize_t, n: cython.Py_ssize_t) -> cython.double:
    """The sum of v[lo:lo + n] in numpy's pairwise order (its pairwise_sum of float64: eight
    accumulators up to 128 values, halves on a multiple of 8 above; under 8 values a plain sum
    from 0.0, where numpy starts from -0.0, the same for these values, all >= +0.0): the bits of
    `np.sum` of the same values."""
    r0: cython.double; r1: cython.double; r2: cython.double; r3: cython.double
    r4: cython.double; r5: cython.double; r6: cython.double; r7: cython.double
    res: cython.double
    i: cython.Py_ssize_t; n2: cython.Py_ssize_t
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += v[i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = v[lo], v[lo + 1], v[lo + 2], v[lo + 3]
        r4, r5, r6, r7 = v[lo + 4], v[lo + 5], v[lo + 6], v[lo + 7]
        i = 8
        while i < n - n % 8:
            r0 += v[lo + i]
            r1 += v[lo + i + 1]
            r2 += v[lo + i + 2]
            r3 += v[lo + i + 3]
            r4 += v[lo + i + 4]
            r5 += v[lo + i + 5]
            r6 += v[lo + i + 6]
            r7 += v[lo + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += v[lo + i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise(v, lo, n2) + _pairwise(v, lo + n2, n - n2)


@cython.boundscheck(False)
@cython.wraparound(False)
def _column(src: cython.longlong[::1], first: cython.Py_ssize_t, step: cython.Py_ssize_t,
            n: cython.Py_ssize_t, us: cython.double[::1], bins: cython.longlong[::1]) -> tuple:
    """n durations [ns] of src from `first` every `step` (a block's column): each as us (a
    negative one as 0) into `us`, each one's bucket counted into `bins` (zeroed first), and
    (sum, max) of the us. A column all under 0.1 us (a virtual clock's lateness, the sink
    column without sinks) is all bucket 0, no log taken."""
    i: cython.Py_ssize_t; b: cython.Py_ssize_t; nb: cython.Py_ssize_t
    x: cython.double; top: cython.double; scale: cython.double; lo: cython.double
    w: cython.longlong
    if not cython.compiled:
        return _column_numpy(src, first, step, n, bins)
    nb, lo, scale = _NB, _LO_US, _SCALE  # C locals: the globals are Python objects
    top = 0.0
    for i in range(n):
        w = src[first + i * step]
        x = cython.cast(cython.double, w if w > 0 else 0) * 1e-3
        us[i] = x
        if x > top:
            top = x
    for b in range(nb):
        bins[b] = 0
    if top < lo:
        bins[0] = n
    else:
        for i in range(n):
            x = us[i]
            if x < lo:
                bins[0] += 1
            else:
                b = cython.cast(cython.Py_ssize_t, c_log(x / lo) * scale) + 1
                bins[b if b < nb else nb - 1] += 1
    return _pairwise(us, 0, n), top


def _column_numpy(src, first: int, step: int, n: int, bins) -> tuple:
    """_column in plain Python, by numpy: the same buckets, max and pairwise sum (numpy's own
    order, which _pairwise follows), so both builds give the same figures."""
    col = np.frombuffer(src, dtype=np.int64)[first:first + (n - 1) * step + 1:step]
    us = np.maximum(col, 0) * 1e-3  # a contiguous copy: its sum is pairwise over it alone
    top = float(us.max())
    out = np.frombuffer(bins, dtype=np.int64)
    out[:] = 0
    if top < _LO_US:
        out[0] = n
    else:
        b = (np.log(np.maximum(us, _LO_US) / _LO_US) * _SCALE).astype(np.int64) + 1
        b[us < _LO_US] = 0
        out[:] = np.bincount(np.minimum(b, _NB - 1), minlength=_NB)
    return float(us.sum()), top


@cython.boundscheck(False)
@cython.wraparound(False)
def _add_bins(counts: list, bins: cython.longlong[::1]) -> None:
    """counts[b] += bins[b] for each bucket b that has any: the scan in C, a Python int added
    only for the few dozen buckets a block fills."""
    b: cython.Py_ssize_t
    if not cython.compiled:  # the few dozen filled buckets, found by numpy
        a = np.frombuffer(bins, dtype=np.int64)
        nz = np.flatnonzero(a)
        for b, c in zip(nz.tolist(), a[nz].tolist()):
            counts[b] += c
        return
    for b in range(len(bins)):
        if bins[b]:
            counts[b] += bins[b]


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
        """Add a 1-D array of integer durations [ns] (numpy's int64, array("q")) at once,
        negative values as 0: replay's fold of a logged block, the loop's alike."""
        n = len(ns)
        if n == 0:
            return
        m = memoryview(ns)
        if m.ndim != 1 or m.itemsize != 8 or m.format not in ("q", "l", "<q", "<l", "=q", "=l"):
            raise TypeError(f"add_ns: one row of 8-byte signed integers, got {m.ndim} "
                            f"dimension(s) of format {m.format!r}")
        if m.readonly or not m.c_contiguous:  # a log's read-only column, a strided view
            m = memoryview(bytearray(m.tobytes()))
        src = m.cast("B").cast("q")
        us, bins = array("d", bytes(8 * n)), array("q", bytes(8 * _NB))
        total, top = _column(src, 0, 1, n, us, bins)
        self.merge(n, total, top, bins)

    def merge(self, n: int, total_us: float, max_us: float, bucket_counts) -> None:
        """Fold in n durations given by their sum, their max and their counts per bucket."""
        self.n += n
        self.total_us += total_us
        if max_us > self.max_us:
            self.max_us = max_us
        if len(bucket_counts) != _NB:  # _add_bins indexes the counts as C, unchecked
            raise ValueError(f"merge: {_NB} bucket counts, got {len(bucket_counts)}")
        _add_bins(self.counts, bucket_counts)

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
    Histograms every `block` ticks (a C loop a column, ~150 us per 1024 ticks, between ticks).
    The loop writes buf[j:j+COLS] itself and calls fold(j) when j reaches `size`, and once at
    the end."""

    NAMES = ("lateness", "compute") + PHASES
    COLS = len(NAMES)

    def __init__(self, hist: dict[str, Histogram] | None = None, block: int = BLOCK) -> None:
        self.size = block * self.COLS
        self.buf = array("q", bytes(8 * self.size))
        self.hist = hist if hist is not None else {name: Histogram() for name in self.NAMES}
        self._us = array("d", bytes(8 * block))  # a column's us, refilled by each fold
        self._bins = array("q", bytes(8 * _NB))  # its bucket counts, alike

    def fold(self, j: int) -> None:
        """Fold the first j // COLS rows of the buffer into the histograms, a column at a time:
        what Histogram.add_ns (replay) makes of that column alone, to the bit (a test holds the
        two equal)."""
        n = min(j, self.size) // self.COLS  # never past the buffer: the loop's C reads it
        if n <= 0:
            return
        for c, name in enumerate(self.NAMES):
            total, top = _column(self.buf, c, self.COLS, n, self._us, self._bins)
            self.hist[name].merge(n, total, top, self._bins)

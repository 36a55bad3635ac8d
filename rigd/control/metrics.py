"""Run metrics of the paper, accumulated online (O(1) memory, so a day-long run costs nothing).

- ss_eRMS = RMS(yr - y) over a configured window (Table 3: 10-150 s, Table 4: 40-900 s);
- ||u||_2 = 2-norm of u sampled every `sample_s` (0.1 s: the paper's figures fit that sampling;
  docs/paper.md, Metrics), with the rate-independent companion sqrt(integral u^2 dt);
- max|u|; total variation sum |u[k+1] - u[k]| at the 0.1 s sampling and at the loop rate;
- ERMS = sqrt(mean((d - dhat)^2)) (23) for the observer examples.
"""

from __future__ import annotations

from math import inf, sqrt

import cython


@cython.cclass  # compiled (rigd/accel.py): an extension type, its attributes C struct fields
class TankStats:
    """One tank's run metrics, accumulated a tick at a time by add()."""

    # its fields, the same in pure Python and compiled (metrics.pxd types them)

    __slots__ = ("_w0", "_w1", "sample_s", "_se", "_ne", "_su2", "_ns", "_next", "_last_s",
                 "_tv_s", "_last", "_tv", "_umax", "_energy", "_t_last", "_sample_idx", "_bad",
                 "_ticks")

    def __init__(self, window: tuple[float, float] = (0.0, inf), sample_s: float = 0.1) -> None:
        self._w0, self._w1 = window
        self.sample_s = sample_s
        self._se = self._su2 = self._next = self._tv_s = self._tv = 0.0
        self._umax = self._energy = 0.0
        self._ne = self._ns = self._sample_idx = self._bad = self._ticks = 0
        self._last_s = self._last = self._t_last = 0.0  # read once _ns / _ticks count one

    def add(self, t: float, y: float, yr: float, u: float) -> None:
        e: float; a: float  # C doubles when compiled (rigd/accel.py)
        if self._w0 <= t <= self._w1:
            e = yr - y
            if e - e == 0.0:  # finite: a NaN/inf level (a sensor fault held safe) is counted apart
                self._se += e * e
                self._ne += 1
            else:
                self._bad += 1
        if t >= self._next - 1e-9:  # sample at 0, sample_s, 2 sample_s, ... (index, no drift)
            self._su2 += u * u
            if self._ns:  # a sample before this one
                self._tv_s += abs(u - self._last_s)
            self._ns += 1
            self._last_s = u
            self._sample_idx += 1
            self._next = self._sample_idx * self.sample_s
        if self._ticks:  # a tick before this one
            self._tv += abs(u - self._last)
            self._energy += self._last * self._last * (t - self._t_last)  # u held over the tick
        self._ticks += 1
        self._last, self._t_last = u, t
        a = abs(u)
        if a > self._umax:
            self._umax = a

    def result(self) -> dict[str, float]:
        return {
            "ss_erms": sqrt(self._se / self._ne) if self._ne else float("nan"),
            "u_norm2": sqrt(self._su2),
            "u_max": self._umax,
            "u_tv": self._tv_s,
            "u_tv_rate": self._tv,
            "u_energy": sqrt(self._energy),
            "samples": self._ns,
            "ss_bad_samples": self._bad,
        }


def erms(d, dhat) -> float:
    """ERMS (23): RMS of the estimation error over the given samples."""
    n = len(d)
    return sqrt(sum((a - b) ** 2 for a, b in zip(d, dhat)) / n) if n else float("nan")

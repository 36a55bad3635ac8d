"""rigd: real-time controller daemon for the Feedback 33-230 coupled-tank rig."""

__version__ = "0.1.0"

import os as _os

# numpy's BLAS threads would spin on the second core after each tiny fold of the timing buffer,
# the core the MCAP writer process needs; rigd's arrays are far too small to gain from them
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from . import accel as _accel

_accel.install()  # before any tick module is imported: compiled or source (rigd/accel.py)

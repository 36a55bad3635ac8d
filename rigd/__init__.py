"""rigd: real-time controller daemon for the Feedback 33-230 coupled-tank rig."""

__version__ = "0.1.0"

from . import accel as _accel

_accel.install()  # before any tick module is imported: compiled or source (rigd/accel.py)

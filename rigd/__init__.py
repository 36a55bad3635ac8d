"""rigd: real-time controller daemon for the Feedback 33-230 coupled-tank rig."""

__version__ = "0.1.0"

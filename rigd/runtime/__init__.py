"""The tick: the loop and its clock, its timing and record, the driver boundary, the events it
keeps, the real-time settings it runs under, and the signals that stop it."""

# The compiled loop's C view of the tick's types (Cython reads this beside loop.py; pure Python
# ignores it): run() holds its clock, driver, law, supervisor and tank statistics in locals of these
# types, so its per-tick calls are C calls to their cpdef methods, not Python method calls.

from rigd.runtime.clock cimport Tick, VirtualClock
from rigd.control.law cimport ControlLaw
from rigd.control.metrics cimport TankStats
from rigd.control.signals cimport value_at
from rigd.safety.supervisor cimport Supervisor
from rigd.drivers.base cimport CompiledDriver, Reading

# the tick's clock reads, in C (loop.py's _now_ns)
from posix.time cimport clock_gettime, timespec, CLOCK_MONOTONIC

# The compiled Supervisor's fields (Cython reads this beside supervisor.py; pure Python ignores
# it). The names are supervisor.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.drivers.base cimport Reading
from rigd.safety.command cimport CommandFilter
from rigd.safety.sensors cimport SensorChecks

cdef class Supervisor:
    cdef public object cfg, n, period_s, emit, state, trip, cause, trips
    cdef public Py_ssize_t beats
    # typed: check() and command() call theirs as C methods (their .pxd declare them cpdef)
    cdef public SensorChecks sensors
    cdef public CommandFilter commands
    cdef public object u_last, commanded
    cdef Py_ssize_t _wd_ns
    cdef object _healthy_since, _logs
    # C calls from the loop (loop.pxd cimports this type); Python callers alike
    cpdef bint check(self, double t, Py_ssize_t lateness_ns, object reading)
    cpdef bint judge(self, double t, Py_ssize_t lateness_ns, object y, double rt, object stale)
    cpdef list command(self, double t, double dt, object u)

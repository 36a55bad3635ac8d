# The compiled SensorChecks's fields (Cython reads this beside sensors.py; pure Python ignores
# it). The names are sensors.py's __slots__, held equal by tests/runtime/test_compiled.py.

cdef class SensorChecks:
    cdef public object cfg, n
    cdef public object y_good  # the command filter's dry-run guard and the supervisor read it
    cdef double _ymin, _ymax, _high, _rate, _jump, _stale_s, _stuck_s, _stuck_du
    cdef object _bad_max
    # per channel, its own C arrays (array("d") / array("q") in __init__), NaN for "none"
    cdef double[::1] _t_good, _fresh_t, _stuck_y, _moved_t, _stuck_lo, _stuck_hi
    cdef long long[::1] _bad
    cdef object _pending
    # a C call from the supervisor (supervisor.pxd cimports this type); Python callers alike
    cpdef tuple check(self, double t, object y, double rt, object stale, object u_last,
                      bint commanded, object fault)
    cdef void _stuck(self, double t, Py_ssize_t i, double v, object u_last)  # a C call from check()

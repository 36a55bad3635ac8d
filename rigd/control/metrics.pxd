# The compiled TankStats's fields (Cython reads this beside metrics.py; pure Python ignores it).
# The names are metrics.py's __slots__, held equal by tests/runtime/test_compiled.py.

cdef class TankStats:
    cdef public double sample_s
    cdef double _w0, _w1, _se, _su2, _next, _tv_s, _tv, _umax, _energy, _last_s, _last, _t_last
    cdef Py_ssize_t _ne, _ns, _sample_idx, _bad, _ticks
    # a C call from the loop (loop.pxd cimports this type); Python callers alike
    cpdef void add(self, double t, double y, double yr, double u)

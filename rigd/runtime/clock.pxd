# The compiled VirtualClock's fields (Cython reads this beside clock.py; pure Python ignores it).
# The names are clock.py's __slots__, held equal by tests/runtime/test_compiled.py.

cdef class Tick:
    cdef public Py_ssize_t k, lateness_ns, skipped
    cdef public double t, dt

cdef class VirtualClock:
    cdef public double period_s, speed  # next() reads them as C
    cdef public object idle  # run.py sets it
    cdef public Tick tick  # the loop reads it
    cdef object _time_ns, _sleep, _w0
    # a C call from the loop (loop.pxd cimports this type); Python callers alike
    cpdef object next(self)

# The compiled ControlLaw's fields (Cython reads this beside law.py; pure Python ignores it).
# The names are law.py's __slots__, held equal by tests/test_compiled.py.

cdef class ControlLaw:
    cdef public object model, observer, controller, limits, open_loop, law_fields
    cdef public double open_loop_until_s
    # the results, read by the recorder, the supervisor and the loop
    cdef public object xhat, dhat, dhat_dot, u_raw, u, saturated, closed_loop, held
    # public: the fast-path test's reference step (tests/test_rt_fastpath.py) steps a copy
    cdef public object _y
    cdef public double _t0
    # a C call from the loop (loop.pxd cimports this type); Python callers alike
    cpdef list step(self, double t, double dt, object y, object yr, object yr_dot)
    cpdef double peak_gain(self)  # a C call from the supervisor's command filter

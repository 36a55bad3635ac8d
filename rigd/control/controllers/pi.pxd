# The compiled PI's fields (Cython reads this beside pi.py; pure Python ignores it). The names
# are pi.py's __slots__, held equal by tests/runtime/test_compiled.py.

cdef class PI:
    cdef public object model, sigma, integral, kp, ti, ki, kd, gains
    cdef public double period_s, tf
    cdef object _aw, _r, _v, _d, _u
    cdef double _dt

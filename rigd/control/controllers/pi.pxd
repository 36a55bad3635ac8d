# The compiled PI's fields (Cython reads this beside pi.py; pure Python ignores it). The names
# are pi.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.control.controllers.base cimport CompiledLaw

cdef class PI(CompiledLaw):
    cdef public object model, sigma, integral, kp, ti, ki, kd, gains
    cdef public double period_s, tf
    cdef object _aw, _r, _v, _d, _u
    cdef double _dt
    # C calls from the law's step (CompiledLaw's, base.pxd); Python callers alike
    cpdef list update_c(self, double[::1] e, double[::1] F, double[::1] dhat_dot, object yr_dot,
                        double t_c)
    cpdef bint adapt(self, double dt, object u, object saturated) except? -1
    cpdef double peak_gain(self) except? -1.0

# The compiled ASMC's fields (Cython reads this beside asmc.py; pure Python ignores it).
# The names are asmc.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.control.controllers.base cimport CompiledLaw, any_saturated, equivalent_one, sign

cdef class ASMC(CompiledLaw):
    cdef public object g, gains
    cdef public list groups, beta, sigma  # lists: their items read and set as C
    cdef public double c, w, delta, beta_max
    cdef list _norm, _u  # its own: items read and set as C
    # C calls from the law's step (CompiledLaw's, base.pxd); Python callers alike
    cpdef list update_c(self, double[::1] e, double[::1] F, double[::1] dhat_dot, object yr_dot,
                        double t_c)
    cpdef bint adapt(self, double dt, object u, object saturated) except? -1
    cpdef double peak_gain(self) except? -1.0

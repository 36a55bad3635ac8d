# The laws' shared C functions and base type (Cython reads this beside base.py; pure Python
# ignores it): the laws (ablsmc.pxd, asmc.pxd, dobsmc.pxd cimport it) call them as C.

cpdef bint any_saturated(object grp, object saturated)
cpdef double sign(double v) noexcept
cpdef double equivalent_one(double g, double f, double dhat_dot, double yr_dot)

cdef class CompiledLaw:  # no fields: the law's step calls these as C (every built-in law)
    cpdef list update_c(self, double[::1] e, double[::1] F, double[::1] dhat_dot, object yr_dot,
                        double t_c)
    cpdef bint adapt(self, double dt, object u, object saturated) except? -1
    cpdef double peak_gain(self) except? -1.0

cdef class NoAdaptation(CompiledLaw):  # no fields: the fixed-gain laws, built-in or a plugin's
    cpdef bint adapt(self, double dt, object u, object saturated) except? -1
    cpdef double peak_gain(self) except? -1.0

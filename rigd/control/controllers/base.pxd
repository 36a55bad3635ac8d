# The laws' shared C functions and base type (Cython reads this beside base.py; pure Python
# ignores it): the laws (ablsmc.pxd, asmc.pxd, dobsmc.pxd cimport it) call them as C.

cpdef bint any_saturated(object grp, object saturated)
cpdef double sign(double v) noexcept
cpdef double equivalent_one(double g, double f, double dhat_dot, double yr_dot)

cdef class NoAdaptation:  # no fields: the fixed-gain laws, compiled or a plugin's, derive from it
    pass

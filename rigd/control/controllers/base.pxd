# The laws' shared C functions and base type (Cython reads this beside base.py; pure Python
# ignores it): the laws (ablsmc.pxd, asmc.pxd, dobsmc.pxd cimport it) call them as C.

cpdef bint any_saturated(object grp, object saturated)
cpdef double sign(double v)
cpdef double equivalent_at(double g, double f, double dd, double yd)

cdef class NoAdaptation:  # no fields: the fixed-gain laws, compiled or a plugin's, derive from it
    pass

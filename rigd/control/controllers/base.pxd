# The laws' shared C functions (Cython reads this beside base.py; pure Python ignores it): the
# laws (ablsmc.pxd and asmc.pxd cimport them) call them as C.

cpdef bint any_saturated(object grp, object saturated)
cpdef double sign(double v) noexcept
cpdef double equivalent_one(double g, double f, double dhat_dot, double yr_dot)

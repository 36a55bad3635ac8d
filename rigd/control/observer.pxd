# The compiled OutputDO's fields and the output DO's per-channel functions (Cython reads this
# beside observer.py; pure Python ignores it): the law (law.pxd cimports them) reads alpha and
# calls gain() and the functions as C.

cpdef double zoh_gain(double alpha, double dt) noexcept
cpdef double zoh_step(double g, double y, double x, double dhat) noexcept
cpdef double dhat_rate(double alpha, double y, double x, double dhat) noexcept

cdef class OutputDO:
    cdef public double alpha
    cdef double _dt, _gain
    cpdef double gain(self, double dt)

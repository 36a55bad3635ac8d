# The compiled OutputDO's fields (Cython reads this beside observer.py; pure Python ignores it):
# the law (law.pxd cimports the type) reads alpha as C.

cdef class OutputDO:
    cdef public double alpha
    cdef double _dt, _gain

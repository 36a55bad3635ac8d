# The compiled fixed-gain laws' fields (Cython reads this beside dobsmc.py; pure Python ignores
# it). The names are dobsmc.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.control.controllers.base cimport NoAdaptation, equivalent_one, sign

cdef class _Switching(NoAdaptation):
    cdef public object g, gains, sigma
    cdef public double c, omega
    cdef object _u

cdef class DOBSMC35(_Switching):
    pass

cdef class DOBSMC36(NoAdaptation):
    cdef public object g, gains, s0, sigma
    cdef public double c, omega1, omega2, lam
    cdef object _u

cdef class NDOSMC(_Switching):
    pass

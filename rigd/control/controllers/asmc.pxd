# The compiled ASMC's fields (Cython reads this beside asmc.py; pure Python ignores it).
# The names are asmc.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.control.controllers.base cimport any_saturated

cdef class ASMC:
    cdef public object g, gains, groups, beta, sigma
    cdef public double c, w, delta, beta_max
    cdef object _norm

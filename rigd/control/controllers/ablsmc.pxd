# The compiled ABLSMC's fields (Cython reads this beside ablsmc.py; pure Python ignores it).
# The names are ablsmc.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.control.controllers.base cimport any_saturated

cdef class ABLSMC:
    cdef public object g, gains, dydu, groups, beta, kappa, sigma, phi
    cdef public double c, w, rho1, rho2, beta_max, kappa_max, dydu_value
    cdef object _gid, _S

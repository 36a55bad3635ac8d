# The compiled open-loop law's fields (Cython reads this beside open_loop.py; pure Python
# ignores it). The names are open_loop.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.control.controllers.base cimport NoAdaptation
from rigd.control.signals cimport value_at

cdef class OpenLoop(NoAdaptation):
    cdef public object n, sigma, gains, signals
    cdef object _u
    cpdef list update_c(self, double[::1] e, double[::1] F, double[::1] dhat_dot, object yr_dot,
                        double t_c)

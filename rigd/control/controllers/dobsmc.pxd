# The compiled fixed-gain laws' fields (Cython reads this beside dobsmc.py; pure Python ignores
# it). The names are dobsmc.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.control.controllers.base cimport NoAdaptation, equivalent_one, sign

cdef class _Switching(NoAdaptation):
    cdef public object g, gains
    cdef public list sigma  # a list: its items read and set as C
    cdef public double c, omega
    cdef list _u  # update()'s output, refilled

cdef class DOBSMC35(_Switching):
    cpdef list update_c(self, double[::1] e, double[::1] F, double[::1] dhat_dot, object yr_dot,
                        double t_c)

cdef class DOBSMC36(NoAdaptation):
    cdef public object g, gains
    cdef public list s0, sigma  # lists: their items read and set as C
    cdef public double c, omega1, omega2, lam
    cdef list _u  # update()'s output, refilled
    cpdef list update_c(self, double[::1] e, double[::1] F, double[::1] dhat_dot, object yr_dot,
                        double t_c)

cdef class NDOSMC(_Switching):
    cpdef list update_c(self, double[::1] e, double[::1] F, double[::1] dhat_dot, object yr_dot,
                        double t_c)

# The compiled ABLSMC's fields and (47)-(48) (Cython reads this beside ablsmc.py; pure Python
# ignores it).
# The names are ablsmc.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.control.controllers.base cimport CompiledLaw, any_saturated, equivalent_one

cpdef double phi(double kappa, double sigma) noexcept  # (47)
cpdef double psi(double sigma, double p) noexcept  # (48)

cdef class ABLSMC(CompiledLaw):
    cdef public object gains, dydu
    cdef public list groups, beta, kappa  # lists: their items read and set as C
    cdef object _g, _sigma, _phi  # read-only properties to Python; sigma and phi array("d"),
    cdef double[::1] _sv, _pv, _gv  # refilled, read and set as C through views, and g's values
    cdef public double c, w, rho1, rho2, beta_max, kappa_max, dydu_value
    cdef long long[::1] _gid  # each channel's gain group (array("q"))
    cdef list _u  # its own: items read and set as C
    cdef object _S
    cdef double _s_all  # S of every channel (1 or, as 0, dt), or NaN: per channel
    # C calls from the law's step (CompiledLaw's, base.pxd); Python callers alike
    cpdef list update_c(self, double[::1] e, double[::1] F, double[::1] dhat_dot, object yr_dot,
                        double t_c)
    cpdef bint adapt(self, double dt, object u, object saturated) except? -1
    cpdef double peak_gain(self) except? -1.0

# The compiled CommandFilter's fields (Cython reads this beside command.py; pure Python ignores
# it). The names are command.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.control.law cimport ControlLaw

cdef class CommandFilter:
    cdef public object n, fault, zero
    cdef public ControlLaw law  # typed: filter() calls its peak_gain() as a C method
    cdef double _umin, _umax, _slew, _dry_s, _dry_u, _dry_rise, _gmax
    cdef object _levels, _dry_t, _dry_y
    # a C call from the supervisor (supervisor.pxd cimports this type); Python callers alike
    cpdef list filter(self, double t, double dt, object u, object u_last)
    cdef list _slew_limit(self, double dt, object out, object u_last)  # a C call from filter()

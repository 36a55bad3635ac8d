# The compiled Supervisor's fields (Cython reads this beside supervisor.py; pure Python ignores
# it). The names are supervisor.py's __slots__, held equal by tests/test_compiled.py.

cdef class Supervisor:
    cdef public object cfg, n, period_s, emit, state, trip, cause, trips, beats
    cdef public object sensors, commands, u_last, commanded
    cdef object _sense, _filter, _wd_ns, _healthy_since, _logs

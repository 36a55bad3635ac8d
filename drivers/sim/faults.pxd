# The compiled FaultInjector's fields (Cython reads this beside faults.py; pure Python ignores
# it). The names are faults.py's __slots__, held equal by tests/runtime/test_compiled.py.

cdef class FaultInjector:
    cdef public object n, pump_range, rng, pending, active
    cdef public double next_s
    cdef public bint sensing, actuating, armed  # the driver reads armed every tick, as C
    cdef object _drop, _sensors, _pumps, _base_k
    # C calls from the sim driver (driver.pxd cimports this type); Python callers alike
    cpdef void before_read(self, double t, object plant)
    cpdef void link(self, double t)
    cpdef object sense(self, double t, list y)
    cpdef object actuate(self, double t, object u)

# The compiled Reading's fields (Cython reads this beside base.py; pure Python ignores it): all
# objects, so a driver's garbage reaches the loop's boundary check as it is.

cdef class Reading:
    cdef public object t, levels, status, stale

cdef class Lifecycle:  # no fields: Driver (a Python class, an ABC) derives from it
    pass

cdef class CompiledDriver(Lifecycle):  # no fields: the sim driver derives from it
    # the tick's calls: C calls from the loop, a Python subclass's override called alike
    cpdef object read(self, double t)
    cpdef void write(self, double t, object u)
    cpdef void safe_state(self)

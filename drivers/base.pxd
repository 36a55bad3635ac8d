# The compiled Reading's fields (Cython reads this beside base.py; pure Python ignores it): all
# objects, so a driver's garbage reaches the loop's boundary check as it is.

cdef class Reading:
    cdef public object t, levels, status, stale

cdef class Lifecycle:  # no fields: Driver (a Python class, an ABC) derives from it
    pass

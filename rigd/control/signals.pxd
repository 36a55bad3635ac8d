# The compiled signals' base type and call (Cython reads this beside signals.py; pure Python
# ignores it): the loop (loop.pxd cimports value_at) and Piecewise call a profile's at() as C.

cdef class Profile:
    cpdef (double, double) at(self, double t)

cpdef (double, double) value_at(object sig, double t)

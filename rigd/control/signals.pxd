# The compiled signals' base type (Cython reads this beside signals.py; pure Python ignores it):
# the loop (loop.pxd cimports it) and Piecewise call a profile's at() as C.

cdef class Profile:
    cpdef (double, double) at(self, double t)

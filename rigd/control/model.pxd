# The compiled TankModel's fields (Cython reads this beside model.py; pure Python ignores it):
# frozen, so read-only to Python; the law (law.pxd cimports the type) reads them as C.

cdef class TankModel:
    cdef readonly object k_odd, k_even

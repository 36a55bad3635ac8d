# The compiled TankModel's fields and (74)'s per-tank functions (Cython reads this beside
# model.py; pure Python ignores it): frozen, so read-only to Python; the law (law.pxd cimports
# them) reads the fields and calls the functions as C.

cpdef double drift(double ko, double x) noexcept
cpdef double rk4(double ko, double ke, double x, double u, double dt) noexcept

cdef class TankModel:
    cdef readonly tuple k_odd, k_even  # tuples: their items read as C

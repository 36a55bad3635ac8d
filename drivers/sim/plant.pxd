# The compiled Plant's fields (Cython reads this beside plant.py; pure Python ignores it).
# The names are plant.py's __slots__, held equal by tests/test_compiled.py.

cdef class Plant:
    cdef public object params  # PlantParams (faults replace it)
    cdef public double t
    cdef public object h, c, p, cmd, rng

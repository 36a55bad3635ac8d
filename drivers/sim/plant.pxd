# The compiled Plant's fields (Cython reads this beside plant.py; pure Python ignores it).
# The names are plant.py's __slots__, held equal by tests/test_compiled.py.

cdef class Plant:
    cdef public object params  # PlantParams (faults replace it)
    cdef public double t
    cdef public object h, c, p, cmd, rng
    # C calls from the sim driver (driver.pxd cimports this type); Python callers alike
    cpdef void command(self, object u)
    cpdef void advance_to(self, double t)
    cpdef void _orifice_steps(self, Py_ssize_t steps, double dt)
    cpdef list true_output(self, double t)
    cpdef list measure(self, double t)

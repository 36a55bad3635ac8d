# The compiled Plant's fields (Cython reads this beside plant.py; pure Python ignores it).
# The names are plant.py's __slots__, held equal by tests/runtime/test_compiled.py.

cdef class PlantParams:
    # frozen: read-only to Python; the numbers C doubles, the rest objects (a list where a tuple
    # is written still works, as in pure Python); in plant.py's order, which is the dataclass's
    cdef readonly object k_odd, k_even, h0
    cdef readonly double h_max
    cdef readonly object coupling
    cdef readonly double coupling_open_s
    cdef readonly object path_a, path_b
    cdef readonly double orifice_k, u_min, u_max, deadband, lag_s, noise_std, quant
    cdef readonly object offset, disturbance
    cdef readonly double max_step_s
    cdef readonly object seed
    cdef readonly bint ideal_sensor

cdef class Plant:
    cdef public PlantParams params  # faults replace it (dataclasses.replace)
    cdef public double t
    cdef public object h, c, p, cmd, rng
    # C calls from the sim driver (driver.pxd cimports this type); Python callers alike
    cpdef void command(self, object u)
    cpdef void advance_to(self, double t)
    cpdef void _orifice_steps(self, Py_ssize_t steps, double dt)
    cpdef list true_output(self, double t)
    cpdef list measure(self, double t)

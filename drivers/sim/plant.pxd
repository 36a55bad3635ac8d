# The compiled Plant's fields (Cython reads this beside plant.py; pure Python ignores it).
# The names are plant.py's __slots__, held equal by tests/runtime/test_compiled.py.

cimport cython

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

@cython.final
cdef class RK4:
    # the state and the constants of a call of Plant.advance_to, as C doubles
    cdef public double h0, h1, c0, c1, p0, p1, u0, u1, ko0, ko1, ke0, ke1, ok, a0, a1, b0, b1
    cdef public double lag, hmax, open_s
    cdef public bint two, orifice, paths, lagged, by_orifice, by_paths
    cdef public object pr  # whose constants these are
    cdef void constants(self, PlantParams pr)
    cdef void prepare(self, PlantParams pr, double t, bint two)
    cdef (double, double, double, double, double, double) rates(self, double h0, double h1,
                                                               double c0, double c1,
                                                               double p0, double p1)
    cdef void step(self, double dt)

cdef class Plant:
    cdef public PlantParams params  # faults replace it (dataclasses.replace)
    cdef public double t
    cdef public object rng
    cdef Py_ssize_t _n
    cdef RK4 _rk4  # the state: levels, paths, pump outputs and command, as C doubles
    cdef list _pair(self, double a, double b)
    # C calls from the sim driver (driver.pxd cimports this type); Python callers alike
    cpdef void command(self, object u)
    cpdef void advance_to(self, double t)
    cpdef list true_output(self, double t)
    cpdef list measure(self, double t)

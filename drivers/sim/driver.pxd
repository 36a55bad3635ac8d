# The compiled sim driver's fields and C methods (Cython reads this beside driver.py; pure
# Python ignores it). The names are driver.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.drivers.base cimport CompiledDriver, Reading
from rigd.drivers.sim.faults cimport FaultInjector
from rigd.drivers.sim.plant cimport Plant

cdef class SimDriver(CompiledDriver):  # read, write and safe_state: its cpdef methods
    cdef public object config, commanded
    cdef public Plant plant
    cdef public FaultInjector faults
    cdef object _zero

cdef Reading _sample(double t, list levels)  # a read's Reading, made as C

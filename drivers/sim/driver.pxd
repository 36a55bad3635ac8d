# The compiled sim driver's C view of its plant (Cython reads this beside driver.py; pure Python
# ignores it): read() and write() call the Plant's cpdef methods as C calls.

from rigd.drivers.sim.plant cimport Plant

# The compiled ControlLaw's fields (Cython reads this beside law.py; pure Python ignores it).
# The names are law.py's __slots__, held equal by tests/runtime/test_compiled.py.

from rigd.control.model cimport TankModel, drift, rk4
from rigd.control.observer cimport OutputDO, dhat_rate, zoh_step
from rigd.control.controllers.base cimport CompiledLaw

cdef class Limits:
    cdef readonly tuple u_min, u_max  # frozen: read-only to Python; items read as C

cdef class ControlLaw:
    # typed: step() reads their fields as C
    cdef public TankModel model
    cdef public OutputDO observer
    cdef public Limits limits
    cdef object _controller, _open_loop  # properties to Python: their setters set _cl, _ocl
    cdef CompiledLaw _cl, _ocl  # the same, when called as C (else None)
    cdef public object law_fields
    cdef public double open_loop_until_s
    # the results, read by the recorder, the supervisor and the loop
    cdef object _xhat, _dhat, _dhat_dot  # array("d"), read-only properties to Python: read
    cdef double[::1] _xv, _dv, _ddv  # and set as C through these views
    cdef public object u_raw, u, saturated, closed_loop, held
    cdef object _y  # the previous measurement
    cdef public double _t0
    cdef object _e, _F  # the controller's inputs (array("d")), refilled each tick as C
    cdef double[::1] _ev, _Fv
    cdef list _ua, _ub, _sat  # step()'s u (two in turn) and saturation flags, refilled
    # a C call from the loop (loop.pxd cimports this type); Python callers alike
    cpdef list step(self, double t, double dt, object y, object yr, object yr_dot)
    cpdef double peak_gain(self)  # a C call from the supervisor's command filter

# The laws' shared C function (Cython reads this beside base.py; pure Python ignores it): the
# adaptive laws (ablsmc.pxd and asmc.pxd cimport it) call it as C.

cpdef bint any_saturated(object grp, object saturated)

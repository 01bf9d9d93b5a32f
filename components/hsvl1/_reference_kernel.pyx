# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=False
"""Compiled twin of :meth:`hsvl1.reference.ReferenceGenerator.do_step` (eqs. 22-23).

Bit-identical to the reference: the same schedule comparisons and the same exact-ZOH updates, in
the reference's order, on C doubles (the build passes ``-ffp-contract=off``: no fused
multiply-add). The filter states stay in the block's lists ``xV``, ``xg`` (updated in place, as the
reference does); the coefficients are those the block computed for the step size, taken from its
cache. A step the reference refuses (a step size other than ``T_s``, a non-finite time) or whose
coefficients are not cached yet for ``h`` is left to the reference: :meth:`ReferenceKernel.step`
returns False and the block runs its Python step. The step runs on a C copy of the filter states
(:meth:`ReferenceKernel.load`, written back into the block's lists by ``store``): the Python
:meth:`ReferenceKernel.step` loads, steps and stores every call; a compiled master loop
(``hsvl1/_unit_kernel.pxi``, :meth:`ReferenceKernel.capsule`) once per chunk.
``tests/core/test_block_kernels.py`` checks the identity.
"""

from libc.math cimport fabs, isfinite

include "_unit_kernel.pxi"


cdef class ReferenceKernel:
    """The step of one :class:`~hsvl1.reference.ReferenceGenerator` (``block``).

    Parameters
    ----------
    block : hsvl1.reference.ReferenceGenerator
    T_s, step_tol : float
        The sample period and the relative tolerance of the step size check.
    """

    cdef object block
    cdef double T_s, step_tol, V0, gamma0
    cdef double thV, sV, th1, s1, th2, s2, th3, s3
    cdef bint loaded
    cdef double h_coef
    cdef double c[24]
    # the C state between load and store
    cdef double xV[3]
    cdef double xg[3]
    cdef double out[2]
    cdef bint state_loaded, dirty
    cdef UnitKernel api

    def __init__(self, object block, double T_s, double step_tol):
        self.block = block
        self.T_s = T_s
        self.step_tol = step_tol
        self.V0 = block._V0
        self.gamma0 = block._gamma0
        (self.thV, self.sV, self.th1, self.s1, self.th2, self.s2, self.th3,
         self.s3) = block._thresholds
        self.loaded = False
        self.state_loaded = False
        self.dirty = False
        self.api.ctx = <void*>self
        self.api.load = _load
        self.api.store = _store
        self.api.step = _step
        self.api.n_in = 0
        self.api.n_out = 2

    def capsule(self):
        """The :data:`CAPSULE_NAME` capsule of this kernel (``hsvl1/_unit_kernel.pxi``)."""
        return unit_capsule(&self.api)

    cdef bint _load(self, double h):
        """The coefficients of step ``h`` from the block's cache (False: not cached for ``h``)."""
        cdef int i
        h_coef = self.block._h_coef
        if h_coef is None or <double>h_coef != h:
            return False
        coef = self.block._coef
        for i in range(24):
            self.c[i] = coef[i]
        self.h_coef = h
        self.loaded = True
        return True

    cdef int load(self) except -1:
        """The filter states ``xV``, ``xg`` into C (not loadable: lists of another length)."""
        cdef int i
        block = self.block
        xV = block.xV
        xg = block.xg
        self.state_loaded = False
        self.dirty = False
        if len(xV) != 3 or len(xg) != 3:
            return 0
        for i in range(3):
            self.xV[i] = xV[i]
            self.xg[i] = xg[i]
        self.state_loaded = True
        return 0

    cdef int store(self) except -1:
        """The C states written back into the block's lists (in place), the held outputs."""
        cdef int i
        if not self.dirty:
            return 0
        block = self.block
        xV = block.xV
        xg = block.xg
        for i in range(3):
            xV[i] = self.xV[i]
            xg[i] = self.xg[i]
        block._out = [self.out[0], self.out[1]]
        self.dirty = False
        return 0

    cdef int cstep(self, double t, double h, double* y) except -1:
        """The step on the C state: 1 taken (outputs into ``y`` when not NULL), 0 not handled."""
        cdef double x0, x1, x2, g0, g1, g2, uV, ug
        cdef const double* c = self.c
        cdef double* xV = self.xV
        cdef double* xg = self.xg
        if not self.state_loaded:
            return 0
        if not (isfinite(h) and fabs(h - self.T_s) <= self.step_tol * self.T_s):
            return 0
        if not isfinite(t):
            return 0
        if not (self.loaded and h == self.h_coef) and not self._load(h):
            return 0
        x0 = xV[0]
        x1 = xV[1]
        x2 = xV[2]
        g0 = xg[0]
        g1 = xg[1]
        g2 = xg[2]
        self.out[0] = self.V0 + x1                                       # y = C x (eqs. 22-23)
        self.out[1] = self.gamma0 + g1
        uV = 0.0                                                         # docs/spec.md, section 5
        if t >= self.thV:
            uV = uV + self.sV
        ug = 0.0
        if t >= self.th1:
            ug = ug + self.s1
        if t >= self.th2:
            ug = ug + self.s2
        if t >= self.th3:
            ug = ug + self.s3
        xV[0] = c[0] * x0 + c[1] * x1 + c[2] * x2 + c[3] * uV             # eq. 22, exact ZOH
        xV[1] = c[4] * x0 + c[5] * x1 + c[6] * x2 + c[7] * uV
        xV[2] = c[8] * x0 + c[9] * x1 + c[10] * x2 + c[11] * uV
        xg[0] = c[12] * g0 + c[13] * g1 + c[14] * g2 + c[15] * ug         # eq. 23, exact ZOH
        xg[1] = c[16] * g0 + c[17] * g1 + c[18] * g2 + c[19] * ug
        xg[2] = c[20] * g0 + c[21] * g1 + c[22] * g2 + c[23] * ug
        if y != NULL:
            y[0] = self.out[0]
            y[1] = self.out[1]
        self.dirty = True
        return 1

    def step(self, double t, double h):
        """``do_step(t, h)`` of the block; False (nothing changed) where the reference is to run
        instead (see the module docstring)."""
        self.load()
        if not self.cstep(t, h, NULL):
            self.state_loaded = False
            return False
        self.store()
        self.state_loaded = False
        return True


cdef int _load(void* ctx) except -1:
    return (<ReferenceKernel>ctx).load()


cdef int _store(void* ctx) except -1:
    return (<ReferenceKernel>ctx).store()


cdef int _step(void* ctx, double t, double h, const double* u, double* y) except -1:
    return (<ReferenceKernel>ctx).cstep(t, h, y)

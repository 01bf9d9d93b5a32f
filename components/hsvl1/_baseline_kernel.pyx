# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=False
"""Compiled twin of :meth:`hsvl1.baseline.BaselineController.do_step` (eq. 11).

Bit-identical to the reference: the same operations in the same order on C doubles (Cython emits
fully parenthesized C; the build passes ``-ffp-contract=off``, so no fused multiply-add is formed).
A step the reference refuses (a non-finite input, ``h <= 0``, ``V <= 0``, an input row of another
length) is not handled here: :meth:`BaselineKernel.step` returns ``None`` and the reference runs
(and raises its error). A compiled master loop calls the same computation on C arrays through the capsule of
:meth:`BaselineKernel.capsule` (``hsvl1/_unit_kernel.pxi``; the held outputs are the only state).
``tests/core/test_block_kernels.py`` checks the identity.
"""

include "_rows.pxi"
include "_unit_kernel.pxi"


cdef class BaselineKernel:
    """The law of one :class:`~hsvl1.baseline.BaselineController` (its ``_law`` constants).

    Parameters
    ----------
    law : tuple
        The block's ``_law``.
    block : hsvl1.baseline.BaselineController, optional
        The block whose held outputs ``_out`` :meth:`capsule`'s store writes.
    """

    cdef double k10, k11, k12, k13, k20, k21, k22, k23, alpha_trim, Phi_trim, de_trim
    cdef object block
    cdef double out[4]
    cdef bint dirty
    cdef UnitKernel api

    def __init__(self, tuple law, object block=None):
        (self.k10, self.k11, self.k12, self.k13, self.k20, self.k21, self.k22, self.k23,
         self.alpha_trim, self.Phi_trim, self.de_trim) = law
        self.block = block
        self.dirty = False
        self.api.ctx = <void*>self
        self.api.load = _load
        self.api.store = _store
        self.api.step = _step
        self.api.n_in = 8
        self.api.n_out = 4

    def capsule(self):
        """The :data:`CAPSULE_NAME` capsule of this kernel (``hsvl1/_unit_kernel.pxi``); ``None``
        when it was built without its block."""
        return None if self.block is None else unit_capsule(&self.api)

    cdef bint compute(self, double h, const double* x, double* y):
        """The held outputs of ``do_step`` into ``y``; False (nothing written) where the
        reference is to run (see the module docstring)."""
        cdef double V, gamma, theta, q, V_ref, gamma_ref, Phi_a, de_a
        cdef double chi0, chi2, chi3, Phi_b, de_b
        cdef Py_ssize_t i
        for i in range(8):
            if not isfinite(x[i]):
                return False
        V, gamma, theta, q, V_ref, gamma_ref, Phi_a, de_a = x[0], x[1], x[2], x[3], x[4], x[5], \
            x[6], x[7]
        if not (isfinite(h) and h > 0.0) or not V > 0.0:
            return False
        chi0 = theta - (gamma_ref + self.alpha_trim)                     # docs/spec.md, section 3
        chi2 = gamma - gamma_ref
        chi3 = V - V_ref
        Phi_b = -(self.k10 * chi0 + self.k11 * q + self.k12 * chi2 + self.k13 * chi3)  # eq. 11
        de_b = -(self.k20 * chi0 + self.k21 * q + self.k22 * chi2 + self.k23 * chi3)   # eq. 11
        y[0] = self.Phi_trim + Phi_b + Phi_a
        y[1] = self.de_trim + de_b + de_a
        y[2] = Phi_b
        y[3] = de_b
        return True

    def step(self, double h, object inputs):
        """The held outputs ``[Phi_c, delta_e_c, Phi_b, delta_e_b]`` of ``do_step(t, h, inputs)``,
        or ``None`` where the reference is to run (see the module docstring)."""
        cdef double x[8]
        cdef double y[4]
        if not read_row(inputs, x, 8):
            return None
        if not self.compute(h, x, y):
            return None
        return [y[0], y[1], y[2], y[3]]


cdef int _load(void* ctx) except -1:
    (<BaselineKernel>ctx).dirty = False
    return 0


cdef int _store(void* ctx) except -1:
    cdef BaselineKernel self = <BaselineKernel>ctx
    if self.dirty:
        self.block._out = [self.out[0], self.out[1], self.out[2], self.out[3]]
        self.dirty = False
    return 0


cdef int _step(void* ctx, double t, double h, const double* u, double* y) except -1:
    cdef BaselineKernel self = <BaselineKernel>ctx
    cdef Py_ssize_t i
    if not self.compute(h, u, self.out):
        return 0
    for i in range(4):
        y[i] = self.out[i]
    self.dirty = True
    return 1

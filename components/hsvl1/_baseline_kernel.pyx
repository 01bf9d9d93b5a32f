# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=False
"""Compiled twin of :meth:`hsvl1.baseline.BaselineController.do_step` (eq. 11).

Bit-identical to the reference: the same operations in the same order on C doubles (Cython emits
fully parenthesized C; the build passes ``-ffp-contract=off``, so no fused multiply-add is formed).
A step the reference refuses (a non-finite input, ``h <= 0``, ``V <= 0``, an input row of another
length) is not handled here: :meth:`BaselineKernel.step` returns ``None`` and the reference runs
(and raises its error). ``tests/core/test_block_kernels.py`` checks the identity.
"""

include "_rows.pxi"


cdef class BaselineKernel:
    """The law of one :class:`~hsvl1.baseline.BaselineController` (its ``_law`` constants)."""

    cdef double k10, k11, k12, k13, k20, k21, k22, k23, alpha_trim, Phi_trim, de_trim

    def __init__(self, tuple law):
        (self.k10, self.k11, self.k12, self.k13, self.k20, self.k21, self.k22, self.k23,
         self.alpha_trim, self.Phi_trim, self.de_trim) = law

    def step(self, double h, object inputs):
        """The held outputs ``[Phi_c, delta_e_c, Phi_b, delta_e_b]`` of ``do_step(t, h, inputs)``,
        or ``None`` where the reference is to run (see the module docstring)."""
        cdef double x[8]
        cdef double V, gamma, theta, q, V_ref, gamma_ref, Phi_a, de_a
        cdef double chi0, chi2, chi3, Phi_b, de_b
        if not read_row(inputs, x, 8):
            return None
        V, gamma, theta, q, V_ref, gamma_ref, Phi_a, de_a = x[0], x[1], x[2], x[3], x[4], x[5], \
            x[6], x[7]
        if not (isfinite(h) and h > 0.0) or not V > 0.0:
            return None
        chi0 = theta - (gamma_ref + self.alpha_trim)                     # docs/spec.md, section 3
        chi2 = gamma - gamma_ref
        chi3 = V - V_ref
        Phi_b = -(self.k10 * chi0 + self.k11 * q + self.k12 * chi2 + self.k13 * chi3)  # eq. 11
        de_b = -(self.k20 * chi0 + self.k21 * q + self.k22 * chi2 + self.k23 * chi3)   # eq. 11
        return [self.Phi_trim + Phi_b + Phi_a, self.de_trim + de_b + de_a, Phi_b, de_b]

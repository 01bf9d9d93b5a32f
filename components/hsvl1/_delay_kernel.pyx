# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=False
"""Compiled twin of :meth:`hsvl1.delay.TransportDelay.do_step`.

The same samples in the same buffer (the block's ``_buffer`` deque of tuples, which stays the
state): the input row is stored, the row ``n`` samples old is taken out and held. No arithmetic,
so identity is by construction; a step the reference refuses (a step size other than ``T_s``, a
non-finite input) or an input row other than two floats is left to the reference:
:meth:`DelayKernel.step` returns False and the block runs its Python step.
``tests/core/test_block_kernels.py`` checks the identity.
"""

include "_rows.pxi"

from libc.math cimport fabs


cdef class DelayKernel:
    """The step of one :class:`~hsvl1.delay.TransportDelay` (``block``).

    Parameters
    ----------
    block : hsvl1.delay.TransportDelay
    T_s, tol : float
        The sample period and the relative tolerance of the step size check.
    """

    cdef object block
    cdef double T_s, tol
    cdef Py_ssize_t n

    def __init__(self, object block, double T_s, double tol):
        self.block = block
        self.T_s = T_s
        self.tol = tol
        self.n = block.n

    def step(self, double h, object inputs):
        """``do_step(t, h, inputs)`` of the block; False (nothing changed) where the reference is
        to run instead (see the module docstring)."""
        cdef double x[2]
        if not (isfinite(h) and fabs(h - self.T_s) <= self.tol * self.T_s):
            return False
        if not read_row(inputs, x, 2):
            return False
        u = (inputs[0], inputs[1])
        if self.n == 0:
            self.block._y = [x[0], x[1]]
            return True
        buffer = self.block._buffer
        buffer.append(u)
        self.block._y = list(buffer.popleft())
        return True

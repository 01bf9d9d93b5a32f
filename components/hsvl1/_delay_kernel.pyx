# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=False
"""Compiled twin of :meth:`hsvl1.delay.TransportDelay.do_step`.

The same samples in the same buffer (the block's ``_buffer`` deque of tuples, which stays the
state): the input row is stored, the row ``n`` samples old is taken out and held. No arithmetic,
so identity is by construction; a step the reference refuses (a step size other than ``T_s``, a
non-finite input) or an input row other than two floats is left to the reference:
:meth:`DelayKernel.step` returns False and the block runs its Python step.
A compiled master loop (``hsvl1/_unit_kernel.pxi``, :meth:`DelayKernel.capsule`) steps a C ring
buffer instead, filled from ``_buffer`` when it loads and written back into it when it stores (the
same samples in the same order).
``tests/core/test_block_kernels.py`` checks the identity.
"""

include "_rows.pxi"
include "_unit_kernel.pxi"

from collections import deque

from cpython.mem cimport PyMem_Free, PyMem_Malloc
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
    # the C state between load and store: the n stored rows, oldest at ``head``
    cdef double* ring
    cdef Py_ssize_t head
    cdef double y[2]
    cdef bint loaded, dirty
    cdef UnitKernel api

    def __cinit__(self):
        self.ring = NULL

    def __init__(self, object block, double T_s, double tol):
        self.block = block
        self.T_s = T_s
        self.tol = tol
        self.n = block.n
        self.ring = <double*>PyMem_Malloc(max(1, 2 * self.n) * sizeof(double))
        if self.ring == NULL:
            raise MemoryError()
        self.loaded = False
        self.dirty = False
        self.api.ctx = <void*>self
        self.api.load = _load
        self.api.store = _store
        self.api.step = _step
        self.api.n_in = 2
        self.api.n_out = 2

    def __dealloc__(self):
        PyMem_Free(self.ring)

    def capsule(self):
        """The :data:`CAPSULE_NAME` capsule of this kernel (``hsvl1/_unit_kernel.pxi``)."""
        return unit_capsule(&self.api)

    cdef int load(self) except -1:
        """``_buffer`` into the ring (not loadable: another length than ``n`` rows of two)."""
        cdef Py_ssize_t i = 0
        buffer = self.block._buffer
        self.loaded = False
        self.dirty = False
        if len(buffer) != self.n:
            return 0
        for u in buffer:
            if len(u) != 2:
                return 0
            self.ring[2 * i] = u[0]
            self.ring[2 * i + 1] = u[1]
            i += 1
        self.head = 0
        self.loaded = True
        return 0

    cdef int store(self) except -1:
        """The ring written back into ``_buffer`` (oldest first), the held outputs into ``_y``."""
        cdef Py_ssize_t i, j
        if not self.dirty:
            return 0
        rows = []
        for i in range(self.n):
            j = (self.head + i) % self.n
            rows.append((self.ring[2 * j], self.ring[2 * j + 1]))
        self.block._buffer = deque(rows)
        self.block._y = [self.y[0], self.y[1]]
        self.dirty = False
        return 0

    cdef int cstep(self, double h, const double* u, double* y) except -1:
        """The step on the ring: 1 taken, 0 not handled (nothing changed)."""
        cdef double* r
        if not self.loaded:
            return 0
        if not (isfinite(h) and fabs(h - self.T_s) <= self.tol * self.T_s):
            return 0
        if not (isfinite(u[0]) and isfinite(u[1])):
            return 0
        if self.n == 0:
            self.y[0] = u[0]
            self.y[1] = u[1]
        else:
            r = self.ring + 2 * self.head
            self.y[0] = r[0]                 # popleft: the row n samples old
            self.y[1] = r[1]
            r[0] = u[0]                      # append: its slot takes the new row
            r[1] = u[1]
            self.head = (self.head + 1) % self.n
        y[0] = self.y[0]
        y[1] = self.y[1]
        self.dirty = True
        return 1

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


cdef int _load(void* ctx) except -1:
    return (<DelayKernel>ctx).load()


cdef int _store(void* ctx) except -1:
    return (<DelayKernel>ctx).store()


cdef int _step(void* ctx, double t, double h, const double* u, double* y) except -1:
    return (<DelayKernel>ctx).cstep(h, u, y)

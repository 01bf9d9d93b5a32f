# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=False
"""Compiled loop of the direct engine: many macro steps of :func:`cosim.engine.schedule.run_loop`
in one call, each unit stepped through its compiled kernel (cosim/README.md, "The compiled direct
loop").

A unit takes part with the C step its block offers (a ``PyCapsule`` named
``hsvl1.unit_kernel.v1``, :meth:`cosim.engine.direct.BlockDriver.unit_kernel`; the contract is
restated here because the master imports nothing of the units' packages): ``load`` (state from the
block's Python attributes into C), ``store`` (back) and ``step(t, h, u, y)`` (1 taken, 0 not
handled with nothing changed, -1 a Python exception).

:meth:`DirectLoop.run` makes, per step ``k``, what :func:`~cosim.engine.schedule.run_loop` makes,
in the same order and with the same doubles: the Jacobi snapshot, each unit's inputs gathered by
index from ``src`` into a buffer, its step, its outputs into the signal vector (a link unit's also
into the snapshot), the breadcrumb words (:mod:`cosim.engine.breadcrumb`), the logged rows. It
returns to the Python loop

* after the last step of the chunk it was given (progress callbacks, signals; the loop stores the
  states, calls back and loads them again),
* at the first unit whose kernel does not handle the step (state stored; the loop runs that unit
  and the rest of the step through their Python steps, which raise or compute exactly as without
  this loop),
* at the first step whose checks might stop the run (a logged value non-finite or beyond
  ``1e300``, so that a sum of them could overflow; an envelope check not passed): the rows are
  written, the loop makes the checks itself, with its messages.

No arithmetic is done here (copies and comparisons only), so the results are those of the Python
loop bit for bit whenever the kernels are those of the Python steps
(``tests/cosim/test_direct_loop.py``). The GIL stays held.
"""

from cpython.exc cimport PyErr_Clear
from cpython.pycapsule cimport PyCapsule_GetPointer, PyCapsule_IsValid
from libc.math cimport fabs, isfinite
from libc.stdint cimport int64_t, uintptr_t
from libc.stdlib cimport calloc, free
from libc.string cimport memcpy

ctypedef int (*unit_sync_fn)(void* ctx) except -1
# the step's -1 (a Python exception) is looked at here, not raised: the exception is cleared and
# the step left to the unit's Python step, which meets the same error (declared without the
# exception value, the same C signature, so that no exception state is saved per call)
ctypedef int (*unit_step_fn)(void* ctx, double t, double h, const double* u, double* y) noexcept

cdef struct UnitKernel:
    void* ctx
    unit_sync_fn load
    unit_sync_fn store
    unit_step_fn step
    Py_ssize_t n_in
    Py_ssize_t n_out

#: The capsule name of the contract above.
CAPSULE = b"hsvl1.unit_kernel.v1"

#: What :meth:`DirectLoop.run` returns as its second value.
DONE = 0
UNIT = 1
CHECK = 2

#: A logged value at or beyond this magnitude makes the loop check the step in Python: below it a
#: sum of fewer than 1e8 values cannot overflow, so the Python check's sum is finite exactly when
#: every value is. A C constant: compared per logged value and step (as a module global it cost a
#: float object and a dictionary lookup each time, a quarter of the loop's time).
cdef double LARGE_C = 1e300
LARGE = LARGE_C


cdef struct Unit:
    UnitKernel* api
    Py_ssize_t n_in
    const Py_ssize_t* in_idx
    double* in_buf
    Py_ssize_t out_start
    Py_ssize_t n_out
    bint link
    int64_t crumb


cdef struct Check:
    Py_ssize_t i
    Py_ssize_t j
    double limit


cdef class DirectLoop:
    """The macro steps of one run.

    Parameters
    ----------
    units : sequence of tuple
        Per unit in execution order: ``(capsule, in_idx, out_start, n_out, link, crumb)``;
        ``in_idx`` an ``intp`` array of the input indices into ``src``, ``crumb`` the breadcrumb
        word of its ``do_step``.
    sig, prev : ndarray
        The signal vector and the Jacobi snapshot (``prev`` ``None`` for Gauss-Seidel: the
        inputs are read from ``sig``).
    data : ndarray
        The ``(n + 1, n_logged)`` rows.
    n_sampled : int
    checks : sequence of tuple
        ``(signal index, minus index or -1, limit)`` of the envelope checks, in order.
    crumb : int
        Address of the breadcrumb's ``int64`` words (``[0]`` unit and call, ``[2]`` step).
    h : float
    keep : object
        What owns the blocks behind the capsules and the arrays (kept alive with this object).
    """

    cdef Unit* units
    cdef Py_ssize_t n_units
    cdef double* sig
    cdef double* prev
    cdef const double* src
    cdef Py_ssize_t n_signals
    cdef double* data
    cdef Py_ssize_t n_rows, S, L
    cdef Check* checks
    cdef Py_ssize_t n_checks
    cdef int64_t* crumb
    cdef double h
    cdef object keep
    cdef double[::1] sig_view, prev_view
    cdef double[:, ::1] data_view
    cdef list buffers

    def __cinit__(self):
        self.units = NULL
        self.checks = NULL

    def __init__(self, units, double[::1] sig, prev, double[:, ::1] data, Py_ssize_t n_sampled,
                 checks, uintptr_t crumb, double h, keep):
        cdef Py_ssize_t i, n_in
        cdef Unit* u
        cdef const Py_ssize_t[::1] idx
        cdef double[::1] buf
        cdef UnitKernel* api
        import numpy as np
        self.sig_view = sig
        self.sig = &sig[0]
        self.n_signals = sig.shape[0]
        if prev is not None:
            self.prev_view = prev
            if self.prev_view.shape[0] != self.n_signals:
                raise ValueError("the Jacobi snapshot and the signal vector differ in length")
            self.prev = &self.prev_view[0]
            self.src = self.prev
        else:
            self.prev = NULL
            self.src = self.sig
        self.data_view = data
        self.data = &data[0, 0]
        self.n_rows = data.shape[0]
        self.L = data.shape[1]
        self.S = n_sampled
        if not (0 <= self.S <= self.L <= self.n_signals):
            raise ValueError("the logged signals do not fit the signal vector")
        self.n_units = len(units)
        self.units = <Unit*>calloc(max(1, self.n_units), sizeof(Unit))
        if self.units == NULL:
            raise MemoryError()
        self.buffers = []
        for i, (capsule, in_idx, out_start, n_out, link, c_step) in enumerate(units):
            if not PyCapsule_IsValid(capsule, CAPSULE):
                raise ValueError(f"unit {i}: not a {CAPSULE.decode()} capsule")
            api = <UnitKernel*>PyCapsule_GetPointer(capsule, CAPSULE)
            idx = in_idx
            n_in = idx.shape[0]
            if api.n_in != n_in or api.n_out != n_out:
                raise ValueError(f"unit {i}: the kernel takes {api.n_in} inputs and gives "
                                 f"{api.n_out} outputs, the schedule {n_in} and {n_out}")
            if not (0 <= out_start and out_start + n_out <= self.n_signals):
                raise ValueError(f"unit {i}: outputs outside the signal vector")
            for k in range(n_in):
                if not 0 <= idx[k] < self.n_signals:
                    raise ValueError(f"unit {i}: input index outside the signal vector")
            buf = np.zeros(max(1, n_in))
            self.buffers.append((idx, buf))
            u = &self.units[i]
            u.api = api
            u.n_in = n_in
            u.in_idx = &idx[0] if n_in else NULL
            u.in_buf = &buf[0]
            u.out_start = out_start
            u.n_out = n_out
            u.link = link
            u.crumb = c_step
        self.n_checks = len(checks)
        self.checks = <Check*>calloc(max(1, self.n_checks), sizeof(Check))
        if self.checks == NULL:
            raise MemoryError()
        for i, (ci, cj, limit) in enumerate(checks):
            if not (0 <= ci < self.n_signals and -1 <= cj < self.n_signals):
                raise ValueError(f"envelope check {i}: index outside the signal vector")
            self.checks[i].i = ci
            self.checks[i].j = cj
            self.checks[i].limit = limit
        self.crumb = <int64_t*>crumb
        self.h = h
        self.keep = keep

    def __dealloc__(self):
        free(self.units)
        free(self.checks)

    def load(self):
        """Every unit's state into its kernel's C copy."""
        cdef Py_ssize_t i
        for i in range(self.n_units):
            self.units[i].api.load(self.units[i].api.ctx)

    def store(self):
        """Every kernel's C state back into its block."""
        cdef Py_ssize_t i
        for i in range(self.n_units):
            self.units[i].api.store(self.units[i].api.ctx)

    def run(self, Py_ssize_t k, Py_ssize_t stop):
        """Steps ``k, k + 1, ...`` up to ``stop`` (exclusive), the states loaded.

        Returns
        -------
        (int, int, int)
            ``(k, DONE, 0)``: steps before ``k == stop`` done; ``(k, UNIT, j)``: step ``k`` done
            up to (excluding) unit ``j``, which did not take it; ``(k, CHECK, 0)``: step ``k``'s
            units and rows done, its checks to be made in Python.
        """
        cdef Py_ssize_t j, i, m
        cdef Unit* u
        cdef double* sig = self.sig
        cdef double* prev = self.prev
        cdef const double* src = self.src
        cdef double* row
        cdef double t, x
        cdef Check* c
        cdef int r
        cdef bint flag
        if not (0 <= k and stop <= self.n_rows - 1):
            raise ValueError(f"steps {k}..{stop} outside the run's {self.n_rows - 1}")
        while k < stop:
            self.crumb[2] = k
            t = k * self.h
            if prev != NULL:
                memcpy(prev, sig, self.n_signals * sizeof(double))
            for j in range(self.n_units):
                u = &self.units[j]
                self.crumb[0] = u.crumb
                for i in range(u.n_in):
                    u.in_buf[i] = src[u.in_idx[i]]
                r = u.api.step(u.api.ctx, t, self.h, u.in_buf, sig + u.out_start)
                if r != 1:
                    if r == -1:
                        PyErr_Clear()    # left to the Python step, which meets the same error
                    return k, UNIT, j
                if u.link and prev != NULL:
                    memcpy(prev + u.out_start, sig + u.out_start, u.n_out * sizeof(double))
            row = self.data + k * self.L
            memcpy(row, sig, self.S * sizeof(double))
            row = self.data + (k + 1) * self.L
            memcpy(row + self.S, sig + self.S, (self.L - self.S) * sizeof(double))
            flag = False
            for m in range(self.L):
                x = sig[m]
                if not (fabs(x) < LARGE_C):     # also NaN
                    flag = True
                    break
            if not flag:
                for i in range(self.n_checks):
                    c = &self.checks[i]
                    if c.j >= 0:
                        x = fabs(sig[c.i] - sig[c.j])
                    else:
                        x = fabs(sig[c.i])
                    if not x <= c.limit:
                        flag = True
                        break
            if flag:
                return k, CHECK, 0
            k += 1
        return k, DONE, 0

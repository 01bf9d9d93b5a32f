# cython: language_level=3, boundscheck=False, wraparound=False
"""Compiled macro step of the FMI master: every unit's ``fmi2SetReal``, ``fmi2DoStep`` and
``fmi2GetReal`` in one C loop.

The master's Python step of one unit (:meth:`cosim.engine.fmi.FmuUnit.stepper`) gathers the unit's
inputs with one ``ndarray.take``, makes three ``ctypes`` calls (about 0.5 us each for the call
alone) and stores three breadcrumbs: with six units about a third of the co-simulation's time per
macro step goes to the Python side of the calls. :class:`MacroStep` makes the same calls, in the
same order, with the same arguments, on the FMU function pointers fmpy resolved
(``FMU2Slave`` loads the binary and instantiates it; nothing else changes): the inputs are copied
from the signal vector by index, ``fmi2SetReal(c, vr, n_in, inputs)``,
``fmi2DoStep(c, t, h, fmi2True)``, ``fmi2GetReal(c, vr, n_out, outputs)`` straight into the
signal vector, the breadcrumb word (:mod:`cosim.engine.breadcrumb`) stored before each call. So the
values every unit sees, and the run's results, are the same bit for bit
(``tests/faults/test_compiled_step.py``). The first status above ``fmi2Warning`` stops the step and is
reported to ``fail``, which raises exactly as the Python step does: the master's loop calls
:meth:`MacroStep.step` itself, like a unit's Python step (cosim/README.md, "One run's path").

The GIL stays held: PythonFMU units run Python code in every call, and a signal handler (Ctrl-C)
runs as soon as the step returns to the master's loop.
"""

from libc.stdint cimport int64_t, uintptr_t
from libc.stdlib cimport calloc, free

ctypedef int (*set_real_t)(void*, const unsigned int*, size_t, const double*)
ctypedef int (*do_step_t)(void*, double, double, int)
ctypedef int (*get_real_t)(void*, const unsigned int*, size_t, double*)

#: A unit's calls in order; ``fail`` gets the index of the one that failed.
CALLS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")


cdef struct Unit:
    void* comp
    set_real_t set_real
    do_step_t do_step
    get_real_t get_real
    size_t n_in
    const Py_ssize_t* in_idx
    const unsigned int* in_vr
    double* in_buf
    size_t n_out
    const unsigned int* out_vr
    double* out
    int64_t c_set
    int64_t c_step
    int64_t c_get


cdef class MacroStep:
    """One macro step of a Gauss-Seidel schedule, compiled.

    Parameters
    ----------
    units : sequence of tuple
        Per unit, in execution order (:func:`cosim.engine.fmi.macro_step_entry` builds one):
        ``(component, fmi2SetReal, fmi2DoStep, fmi2GetReal,
        n_in, in_idx, in_vr, in_buf, n_out, out_vr, out, c_set, c_step, c_get)``; the first
        four and the five buffers as addresses (int), ``in_idx`` the address of ``n_in``
        ``Py_ssize_t`` indices into ``src``, ``out`` the address in the signal vector where the
        ``n_out`` outputs go, ``c_*`` the breadcrumb words of the three calls.
    src : int
        Address of the signal vector the inputs are read from (``n_in`` doubles per unit at the
        given indices).
    crumb : int
        Address of the breadcrumb word (``int64``).
    h : float
        Communication step size [s].
    keep : object
        Whatever owns the memory behind the addresses (kept alive as long as this object).
    fail : callable, optional
        ``fail(unit index, index into CALLS, FMI status, t)``, called when a call failed (it
        raises).
    """

    cdef Unit* units
    cdef Py_ssize_t n
    cdef const double* src
    cdef int64_t* crumb
    cdef double h
    cdef object keep
    cdef object fail

    def __cinit__(self, units, uintptr_t src, uintptr_t crumb, double h, keep, fail=None):
        cdef Py_ssize_t i
        cdef Unit* u
        self.n = len(units)
        self.units = <Unit*> calloc(max(1, self.n), sizeof(Unit))
        if self.units == NULL:
            raise MemoryError()
        for i, spec in enumerate(units):
            (comp, set_real, do_step, get_real, n_in, in_idx, in_vr, in_buf, n_out, out_vr, out,
             c_set, c_step, c_get) = spec
            if not (comp and do_step and get_real and (set_real or not n_in)):
                raise ValueError(f"unit {i}: a null component or FMI function pointer")
            u = &self.units[i]
            u.comp = <void*> <uintptr_t> comp
            u.set_real = <set_real_t> <uintptr_t> set_real
            u.do_step = <do_step_t> <uintptr_t> do_step
            u.get_real = <get_real_t> <uintptr_t> get_real
            u.n_in = n_in
            u.in_idx = <const Py_ssize_t*> <uintptr_t> in_idx
            u.in_vr = <const unsigned int*> <uintptr_t> in_vr
            u.in_buf = <double*> <uintptr_t> in_buf
            u.n_out = n_out
            u.out_vr = <const unsigned int*> <uintptr_t> out_vr
            u.out = <double*> <uintptr_t> out
            u.c_set = c_set
            u.c_step = c_step
            u.c_get = c_get
        self.src = <const double*> src
        self.crumb = <int64_t*> crumb
        self.h = h
        self.keep = keep
        self.fail = fail

    def __dealloc__(self):
        free(self.units)

    cdef object _failed(self, Py_ssize_t i, int call, int status, double t):
        if self.fail is not None:
            self.fail(i, call, status, t)
        return i

    def step(self, double t):
        """Step every unit from ``t`` by ``h``; ``-1`` if all calls returned OK or warning, else
        (``fail`` not given or returned) the index of the unit whose call failed."""
        cdef Py_ssize_t i
        cdef size_t j
        cdef int st
        cdef Unit* u
        cdef const double* src = self.src
        cdef int64_t* crumb = self.crumb
        cdef double h = self.h
        for i in range(self.n):
            u = &self.units[i]
            if u.n_in:
                crumb[0] = u.c_set
                for j in range(u.n_in):
                    u.in_buf[j] = src[u.in_idx[j]]
                st = u.set_real(u.comp, u.in_vr, u.n_in, u.in_buf)
                if st > 1:
                    return self._failed(i, 0, st, t)
            crumb[0] = u.c_step
            st = u.do_step(u.comp, t, h, 1)
            if st > 1:
                return self._failed(i, 1, st, t)
            crumb[0] = u.c_get
            st = u.get_real(u.comp, u.out_vr, u.n_out, u.out)
            if st > 1:
                return self._failed(i, 2, st, t)
        return -1

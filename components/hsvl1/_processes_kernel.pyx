# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=False
"""Compiled twin of :meth:`hsvl1.vehicle.Vehicle.do_step` around the RK4: the scenario processes.

What the vehicle's step does besides integrating (docs/spec.md, sections 2 and 4): the input
disturbance in force at ``t`` (sample ``k`` of its grid, :func:`hsvl1.sampling.sample_index`) and
the actuator effectiveness at ``t``
(:meth:`hsvl1.scenario_processes.ScenarioProcesses.disturbances`, ``effectiveness``), the actuator
limits, and after the step the diagnostic outputs at ``t + h`` (aerodynamic factors, geometry,
mass and inertia, the disturbance in force at ``t + h``). The RK4 itself is the compiled vehicle kernel
(``hsvl1._rk4_kernel.Integrator``: ``rk4_hold`` / ``rk4_hold_processes`` with the arguments
:meth:`Vehicle.do_step` gives them, the vehicle's constant coefficients read once), its
time-varying coefficients computed there (``Processes``).

Bit-identical to the reference: the same operations in the same order on C doubles (the build
passes ``-ffp-contract=off``: no fused multiply-add), ``round`` as Python's (half to even, ``rint``
in the default rounding mode), ``min``/``max`` with Python's comparisons, the disturbance samples
read from the processes' own lazily drawn sequence (extended through the same Python call when a
sample is not drawn yet). The state stays in the block (``state``, ``time``, ``_next_k``,
``_outputs``). A step the reference refuses or ends with an exception (a non-finite command, a
step ``h <= 0``, a negative or huge step index, an RK4 that fails or leaves the floating-point
range) is left to the reference: :meth:`VehicleStep.step` returns False with the block unchanged
and the block runs its Python step, which recomputes the same RK4 and raises its refusal.
The step runs on a C copy of the state (:meth:`VehicleStep.load`, written back by
:meth:`VehicleStep.store`): the Python :meth:`VehicleStep.step` loads, steps and stores every call;
a compiled master loop (``hsvl1/_unit_kernel.pxi``, :meth:`VehicleStep.capsule`) loads once, steps
many times and stores at the end of its chunk.
``tests/core/test_block_kernels.py`` checks the identity.
"""

from cpython.float cimport PyFloat_AS_DOUBLE, PyFloat_CheckExact
from cpython.list cimport PyList_GET_ITEM, PyList_GET_SIZE
from cpython.exc cimport PyErr_Clear, PyErr_ExceptionMatches
from libc.math cimport fabs, floor, isfinite, rint
from libc.stdint cimport uintptr_t

include "_unit_kernel.pxi"


cdef inline double _sample_index(double t, double period, double tol):
    """:func:`hsvl1.sampling.sample_index` on C doubles (a float holding the integer index)."""
    cdef double q = t / period
    cdef double r = rint(q)
    cdef double a = fabs(r)
    if a < 1.0:
        a = 1.0
    if fabs(q - r) <= tol * a:
        return r
    return floor(q)

#: The RK4 of hsvl1._rk4_kernel on C arrays and its aerodynamic factors (Integrator.c_api).
ctypedef int (*integrator_step_fn)(void* ctx, const double* x, double* out, double Phi_in,
                                   double delta_e_in, double t, double h,
                                   int substeps) except -1
ctypedef int (*factors_fn)(void* ctx, double t, double* e) except -1
ctypedef int (*prepare_fn)(void* ctx) except -1

DEF N_OUT = 24


cdef class VehicleStep:
    """The step of one :class:`~hsvl1.vehicle.Vehicle` (``block``) around its RK4.

    Parameters
    ----------
    block : hsvl1.vehicle.Vehicle
        The vehicle (built: nominal parameters, processes, compiled processes in place).
    integrator : hsvl1._rk4_kernel.Integrator
        The compiled RK4 of the block's coefficients (and compiled processes where they vary);
        its ``step(x, Phi_in, delta_e_in, t, h, substeps)`` is what :meth:`Vehicle.do_step`
        computes with :func:`hsvl1.model.rk4_hold` / ``rk4_hold_processes``.
    """

    cdef object block, proc, kp, integrator, dist, dist_buf
    cdef double[:, ::1] dist_rows
    cdef Py_ssize_t n_dist
    cdef bint disturbed, reduced, param, aero_on, varying
    cdef double scale_Phi, scale_de, eff_Phi, t_Phi, eff_de, t_de, frac, T_sim
    cdef double Phi_min, Phi_max, de_max, m, Iyy, g0, g1, g2, dist_period, dist_tol
    cdef double long_step
    cdef int substeps
    cdef prepare_fn rk4_prepare
    cdef integrator_step_fn rk4
    cdef void* rk4_ctx
    cdef factors_fn factors
    cdef void* factors_ctx
    # the C state between load and store
    cdef double x[12]
    cdef double time
    cdef Py_ssize_t next_k
    cdef double out[N_OUT]
    cdef bint loaded, dirty, prepared
    cdef UnitKernel api

    def __init__(self, object block, object integrator):
        cdef uintptr_t p, f, fc, a, ac
        proc = block.processes
        s = proc.settings
        n = block.nominal
        self.block = block
        self.proc = proc
        self.kp = block._kernel_processes
        self.integrator = integrator
        self.substeps = block.substeps
        self.varying = proc.time_varying
        if self.varying and self.kp is None:
            raise ValueError("time-varying processes need the compiled processes of the RK4")
        self.disturbed = s.input_disturbance
        self.dist = proc._dist
        self.dist_buf = None
        self.n_dist = 0
        self.scale_Phi, self.scale_de = proc._dist_scale
        self.reduced = s.reduced_control
        self.eff_Phi, self.eff_de = s.Phi_effectiveness, s.delta_e_effectiveness
        self.t_Phi, self.t_de = s.fault_onsets()      # hsvl1.sampling.event_onset
        self.param = s.parametric_variation
        self.frac, self.T_sim = s.mass_loss_fraction, s.T_sim
        self.aero_on = s.aero_uncertainty
        c_api = getattr(integrator, "c_api", None)
        if c_api is not None:
            p, f, fc, a, ac = c_api()
        else:            # an integrator of another kind (a test's wrapper): its Python step
            p = f = fc = a = ac = 0
        self.rk4_prepare = <prepare_fn>p
        self.rk4 = <integrator_step_fn>f
        self.rk4_ctx = <void*>fc
        self.factors = <factors_fn>a
        self.factors_ctx = <void*>ac
        if self.aero_on and self.factors == NULL and self.kp is None:
            raise ValueError("the aerodynamic uncertainty needs the compiled processes of the RK4")
        self.Phi_min, self.Phi_max, self.de_max = n.Phi_min, n.Phi_max, n.de_max
        self.m, self.Iyy = n.m, n.Iyy
        self.g0, self.g1, self.g2 = proc.geometry_factors
        self.dist_period, self.dist_tol = block.disturbance_grid
        self.long_step = block.long_step   # T_s (1 + STEP_TOL): above it, the reference
        self.loaded = False
        self.dirty = False
        self.api.ctx = <void*>self
        self.api.load = _load
        self.api.store = _store
        self.api.step = _step
        self.api.n_in = len(block.INPUTS)
        self.api.n_out = N_OUT

    def capsule(self):
        """The :data:`CAPSULE_NAME` capsule of this kernel (``hsvl1/_unit_kernel.pxi``)."""
        return unit_capsule(&self.api)

    cdef int _disturbance(self, Py_ssize_t k, double* d) except -1:
        """``d = ScenarioProcesses.disturbances(k)`` (sample ``k`` of the lazy sequence)."""
        if not self.disturbed:
            d[0] = 0.0
            d[1] = 0.0
            return 0
        if k >= self.n_dist or self.dist._buf is not self.dist_buf:   # or a state was set
            self.dist[k]                     # the reference's read: draws as it would
            self.dist_buf = self.dist._buf
            self.dist_rows = self.dist.array
            self.n_dist = self.dist_rows.shape[0]
        d[0] = self.dist_rows[k, 0] * self.scale_Phi
        d[1] = self.dist_rows[k, 1] * self.scale_de
        return 0

    cdef int load(self) except -1:
        """The block's ``state`` into C (not loadable: a state that is not 12 numbers), the RK4
        prepared for the steps until :meth:`store` (``_integrator_prepare``)."""
        cdef Py_ssize_t j
        state = self.block.state
        self.loaded = False
        self.dirty = False
        if type(state) is not list or PyList_GET_SIZE(state) != 12:
            return 0
        for j in range(12):
            self.x[j] = <double>(<object>PyList_GET_ITEM(state, j))
        self.loaded = True
        self.prepared = False
        return 0

    cdef int store(self) except -1:
        """What the C steps since :meth:`load` changed, written back into the block."""
        cdef Py_ssize_t j
        cdef double* x = self.x
        if not self.dirty:
            return 0
        block = self.block
        block.state = [x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11]]
        block.time = self.time
        block._next_k = self.next_k
        block._outputs = [self.out[j] for j in range(N_OUT)]
        self.dirty = False
        return 0

    cdef int cstep(self, double t, double h, double Phi_c, double de_c, double* y) except -1:
        """The step on the C state: 1 taken (outputs into ``y`` when not NULL), 0 not handled
        (nothing changed)."""
        cdef double q, q1, v, Phi_in, de_in, eff_P, eff_e, mi, t1
        cdef double d[2]
        cdef double e[5]
        cdef double xn[12]
        cdef double* o = self.out
        cdef Py_ssize_t k, k1, j
        cdef int r
        if not self.loaded:
            return 0
        if not (isfinite(Phi_c) and isfinite(de_c)):
            return 0
        if not (h > 0.0 and isfinite(h)):
            return 0
        if h > self.long_step:       # more substeps than `substeps` (vehicle.substeps_for)
            return 0
        q = _sample_index(t, self.dist_period, self.dist_tol)        # the sample at t
        q1 = _sample_index(t + h, self.dist_period, self.dist_tol)   # ... and at t + h
        if not (q >= 0.0 and q1 < 1073741824.0):
            return 0
        k = <Py_ssize_t>q
        k1 = <Py_ssize_t>q1
        self._disturbance(k, d)
        eff_P = 1.0
        eff_e = 1.0
        if self.reduced:                                 # ScenarioProcesses.effectiveness
            eff_P = self.eff_Phi if t >= self.t_Phi else 1.0
            eff_e = self.eff_de if t >= self.t_de else 1.0
        v = Phi_c + d[0]                                 # docs/spec.md, sections 2 and 4
        if self.Phi_min > v:
            v = self.Phi_min
        if self.Phi_max < v:
            v = self.Phi_max
        Phi_in = eff_P * v
        v = de_c + d[1]
        if -self.de_max > v:
            v = -self.de_max
        if self.de_max < v:
            v = self.de_max
        de_in = eff_e * v
        try:
            if self.rk4 == NULL:
                self._python_rk4(xn, Phi_in, de_in, t, h)
            else:
                if not self.prepared:          # where Integrator.step reads the coefficients
                    self.rk4_prepare(self.rk4_ctx)
                    self.prepared = True
                self.rk4(self.rk4_ctx, self.x, xn, Phi_in, de_in, t, h, self.substeps)
        except (ArithmeticError, ValueError):
            return 0
        for j in range(12):
            if not isfinite(xn[j]):
                return 0
        # -- the step is taken: state, time, outputs at t + h (Vehicle._update_outputs) ---------
        t1 = t + h
        if self.aero_on and self.factors != NULL:
            self.factors(self.factors_ctx, t1, e)
        elif self.aero_on:
            a = self.kp.aero_factors(t1)
            for j in range(5):
                e[j] = a[j]
        else:
            e[0] = e[1] = e[2] = e[3] = e[4] = 1.0
        mi = (1.0 - self.frac * t1 / self.T_sim) if self.param else 1.0
        self._disturbance(k1, d)
        for j in range(12):
            self.x[j] = xn[j]
        self.time = t1
        self.next_k = k1
        o[0] = xn[0]
        o[1] = xn[1]
        o[2] = xn[2]
        o[3] = xn[3]
        o[4] = xn[4]
        o[5] = xn[2] - xn[1]
        for j in range(6):
            o[6 + j] = xn[5 + j]
        o[11] = xn[11]
        for j in range(5):
            o[12 + j] = e[j]
        o[17] = self.g0
        o[18] = self.g1
        o[19] = self.g2
        o[20] = mi * self.m
        o[21] = mi * self.Iyy
        o[22] = d[0]
        o[23] = d[1]
        if y != NULL:
            for j in range(N_OUT):
                y[j] = o[j]
        self.dirty = True
        return 1

    cdef int _python_rk4(self, double* xn, double Phi_in, double de_in, double t,
                         double h) except -1:
        """``xn`` = the integrator's Python ``step`` from the C state (an integrator without
        ``c_api``)."""
        cdef Py_ssize_t j
        x = self.integrator.step([self.x[j] for j in range(12)], Phi_in, de_in, t, h,
                                 self.substeps)
        for j in range(12):
            xn[j] = x[j]
        return 0

    def step(self, double t, double h, object inputs):
        """``do_step(t, h, inputs)`` of the block; False (nothing changed) where the reference
        is to run instead (see the module docstring)."""
        if type(inputs) is not list or PyList_GET_SIZE(inputs) < 2:
            return False
        a0 = <object>PyList_GET_ITEM(inputs, 0)
        a1 = <object>PyList_GET_ITEM(inputs, 1)
        if not (PyFloat_CheckExact(a0) and PyFloat_CheckExact(a1)):
            return False
        self.load()
        if not self.cstep(t, h, PyFloat_AS_DOUBLE(a0), PyFloat_AS_DOUBLE(a1), NULL):
            self.loaded = False
            return False
        self.store()
        self.loaded = False
        return True


cdef int _load(void* ctx) except -1:
    return (<VehicleStep>ctx).load()


cdef int _store(void* ctx) except -1:
    return (<VehicleStep>ctx).store()


cdef int _step(void* ctx, double t, double h, const double* u, double* y) except -1:
    return (<VehicleStep>ctx).cstep(t, h, u[0], u[1], y)

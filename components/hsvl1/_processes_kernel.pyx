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
in the default rounding mode) and ``floor`` in :func:`hsvl1.sampling.sample_index`, ``min``/``max`` with Python's comparisons, the disturbance samples
read from the processes' own lazily drawn sequence (extended through the same Python call when a
sample is not drawn yet). The state stays in the block (``state``, ``time``, ``_next_k``,
``_outputs``). A step the reference refuses or ends with an exception (a non-finite command, a
step ``h <= 0``, a negative or huge step index, an RK4 that fails or leaves the floating-point
range) is left to the reference: :meth:`VehicleStep.step` returns False with the block unchanged
and the block runs its Python step, which recomputes the same RK4 and raises its refusal.
``tests/core/test_block_kernels.py`` checks the identity.
"""

from cpython.float cimport PyFloat_AS_DOUBLE, PyFloat_CheckExact
from cpython.list cimport PyList_GET_ITEM, PyList_GET_SIZE
from libc.math cimport fabs, floor, isfinite, rint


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

    cdef object block, proc, kp, integrator, dist, aero
    cdef bint disturbed, reduced, param, aero_on, varying
    cdef double scale_Phi, scale_de, eff_Phi, t_Phi, eff_de, t_de, frac, T_sim
    cdef double Phi_min, Phi_max, de_max, m, Iyy, g0, g1, g2, dist_period, dist_tol
    cdef int substeps

    def __init__(self, object block, object integrator):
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
        self.scale_Phi, self.scale_de = proc._dist_scale
        self.reduced = s.reduced_control
        self.eff_Phi, self.t_Phi = s.Phi_effectiveness, s.Phi_fault_time
        self.eff_de, self.t_de = s.delta_e_effectiveness, s.delta_e_fault_time
        self.param = s.parametric_variation
        self.frac, self.T_sim = s.mass_loss_fraction, s.T_sim
        self.aero_on = s.aero_uncertainty
        self.aero = self.kp.aero_factors if self.kp is not None else proc.aero_factors
        self.Phi_min, self.Phi_max, self.de_max = n.Phi_min, n.Phi_max, n.de_max
        self.m, self.Iyy = n.m, n.Iyy
        self.g0, self.g1, self.g2 = proc.geometry_factors
        self.dist_period, self.dist_tol = block.disturbance_grid

    cdef int _disturbance(self, Py_ssize_t k, double* d) except -1:
        """``d = ScenarioProcesses.disturbances(k)`` (sample ``k`` of the lazy sequence)."""
        cdef list samples
        if not self.disturbed:
            d[0] = 0.0
            d[1] = 0.0
            return 0
        samples = self.dist._samples
        if k >= PyList_GET_SIZE(samples):
            self.dist[k]                     # the reference's read: draws as it would
            samples = self.dist._samples
        z = samples[k]
        d[0] = <double>z[0] * self.scale_Phi
        d[1] = <double>z[1] * self.scale_de
        return 0

    def step(self, double t, double h, object inputs):
        """``do_step(t, h, inputs)`` of the block; False (nothing changed) where the reference
        is to run instead (see the module docstring)."""
        cdef double Phi_c, de_c, q, q1, v, Phi_in, de_in, eff_P, eff_e, mi, t1
        cdef double d[2]
        cdef double e[5]
        cdef Py_ssize_t k, k1, j
        cdef list x
        if type(inputs) is not list or PyList_GET_SIZE(inputs) < 2:
            return False
        a0 = <object>PyList_GET_ITEM(inputs, 0)
        a1 = <object>PyList_GET_ITEM(inputs, 1)
        if not (PyFloat_CheckExact(a0) and PyFloat_CheckExact(a1)):
            return False
        Phi_c = PyFloat_AS_DOUBLE(a0)
        de_c = PyFloat_AS_DOUBLE(a1)
        if not (isfinite(Phi_c) and isfinite(de_c)):
            return False
        if not (h > 0.0 and isfinite(h)):
            return False
        q = _sample_index(t, self.dist_period, self.dist_tol)        # the sample at t
        q1 = _sample_index(t + h, self.dist_period, self.dist_tol)   # ... and at t + h
        if not (q >= 0.0 and q1 < 1073741824.0):
            return False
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
        block = self.block
        try:
            x = self.integrator.step(block.state, Phi_in, de_in, t, h, self.substeps)
        except (ArithmeticError, ValueError):
            return False
        for j in range(12):
            if not isfinite(PyFloat_AS_DOUBLE(<object>PyList_GET_ITEM(x, j))):
                return False
        # -- the step is taken: state, time, outputs at t + h (Vehicle._update_outputs) ---------
        t1 = t + h
        if self.aero_on:
            a = self.aero(t1)
            e[0] = a[0]
            e[1] = a[1]
            e[2] = a[2]
            e[3] = a[3]
            e[4] = a[4]
        else:
            e[0] = e[1] = e[2] = e[3] = e[4] = 1.0
        mi = (1.0 - self.frac * t1 / self.T_sim) if self.param else 1.0
        self._disturbance(k1, d)
        block.state = x
        block.time = t1
        block._next_k = k1
        block._outputs = [x[0], x[1], x[2], x[3], x[4], x[2] - x[1], x[5], x[6], x[7], x[8],
                          x[9], x[11], e[0], e[1], e[2], e[3], e[4], self.g0, self.g1, self.g2,
                          mi * self.m, mi * self.Iyy, d[0], d[1]]
        return True

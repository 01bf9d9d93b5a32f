# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=False
"""Compiled twin of :func:`hsvl1.model.rk4_hold_python`.

The same RK4 on the same right-hand side (seed eqs. 1-5, docs/spec.md, section 2), on C doubles. It is
meant to be *bit-identical* to the pure-Python reference, so that switching between the two never
changes a result:

* every expression is written in the reference's order (Cython emits fully parenthesized C, and
  the build passes ``-ffp-contract=off`` so no fused multiply-add is formed);
* ``x ** n`` goes through :func:`_py_pow`, which is CPython's ``float.__pow__`` for the cases met
  here (``pow(|x|, n)`` negated for odd ``n``); the build passes ``-fno-builtin-pow`` so the C
  compiler does not turn ``pow(x, 2.0)`` into ``x * x``;
* ``exp``, ``sin``, ``cos`` are the same libm functions CPython's :mod:`math` calls, and raise the
  same exceptions (``OverflowError`` on overflow, ``ValueError`` for ``sin(inf)``), as does
  division by zero (``ZeroDivisionError``, Cython's ``cdivision=False``).

The time-varying scenario processes have a compiled twin as well: :class:`Processes`
evaluates :meth:`hsvl1.scenario_processes.ScenarioProcesses.apply` followed by
:func:`hsvl1.model._scaled_terms` at each stage time, in the same operations and order, on the
same samples (read from the process's own lazily drawn sequence, which it extends through the same
Python call when a stage needs a sample not drawn yet), so :func:`rk4_hold_processes` needs no
Python callback per stage and gives the result of :func:`rk4_hold` with ``apply`` bit for bit.

``tests/core/test_rk4_kernel.py`` checks the identity on random states, with and without
time-varying coefficients (callback and compiled processes), and the exceptions.
"""

from libc.math cimport exp, sin, cos, pow, fabs, floor, isinf, isfinite, isnan
from libc.stdint cimport uintptr_t


cdef double _py_pow(double x, double n) except? -1.0:
    """``x ** n`` for a positive integral ``n``, as CPython's ``float_pow`` computes it."""
    cdef bint negate = False
    cdef double r
    if isnan(x) or isinf(x):
        return pow(x, n)            # float_pow: nan stays nan; inf ** n is +-inf, no error
    if x == 0.0:
        return x if fmod_odd(n) else 0.0
    if x < 0.0:
        x = -x
        negate = fmod_odd(n)
    if x == 1.0:
        return -1.0 if negate else 1.0
    r = pow(x, n)
    if isinf(r):  # CPython: OverflowError on overflow (glibc reports no error on underflow)
        raise OverflowError("(34, 'Numerical result out of range')")
    return -r if negate else r


cdef inline bint fmod_odd(double n):
    """``n`` is an odd integer (``n`` is integral here)."""
    return fabs(n - 2.0 * floor(n / 2.0)) == 1.0


cdef inline double _exp(double x) except? -1.0:
    """:func:`math.exp`: ``OverflowError`` when a finite argument overflows."""
    cdef double r = exp(x)
    if isinf(r) and isfinite(x):
        raise OverflowError("math range error")
    return r


cdef inline double _sin(double x) except? -1.0:
    """:func:`math.sin`: ``ValueError`` for an infinite argument."""
    if isinf(x):
        raise ValueError("math domain error")
    return sin(x)


cdef inline double _cos(double x) except? -1.0:
    """:func:`math.cos`: ``ValueError`` for an infinite argument."""
    if isinf(x):
        raise ValueError("math domain error")
    return cos(x)


cdef struct Constants:
    # coefficients never rescaled by the scenario processes, and constants derived from them
    double rho0, h0, hs, g
    double CL_0, CD_a2, CD_de2, CD_de, CD_0, CM_a2, CM_0
    double b1, b2, b3, b4, b5, b6, b7, b8
    double p1, p2
    double zw1, zw2, w1sq, w2sq
    double N1_a2, N1_a, N1_0, N2_a2, N2_a, N2_0
    double zwe, we2, we2_in, tau_e, delta_e_in
    # rescaled coefficients (re-read per stage when apply is given): hsvl1.model._scaled_terms
    double CL_a, CL_de, CD_a, CM_a, ce, m, Iyy, S, cbar, zT, k1, k2, k12, det


cdef int _load_scaled(Constants* k, object terms) except -1:
    (k.CL_a, k.CL_de, k.CD_a, k.CM_a, k.ce, k.m, k.Iyy, k.S, k.cbar, k.zT,
     k.k1, k.k2, k.k12, k.det) = terms
    return 0


cdef int _f(const Constants* k, const double* s, double* out) except -1:
    """Right-hand side, written as ``f`` in :func:`hsvl1.model.rk4_hold_python`."""
    cdef double V = s[0], gamma = s[1], theta = s[2], q = s[3], hh = s[4]
    cdef double eta1 = s[5], eta1_dot = s[6], eta2 = s[7], eta2_dot = s[8]
    cdef double Phi = s[9], Phi_dot = s[10], de = s[11]
    cdef double alpha, qbar, a2, CL, CD, CM, T, qS, M, sin_g, F1, F2, e1, e2
    alpha = theta - gamma
    qbar = 0.5 * (k.rho0 * _exp(-(hh - k.h0) / k.hs)) * V * V                 # eqs. 2, 4
    a2 = alpha * alpha
    CL = k.CL_a * alpha + k.CL_de * de + k.CL_0                                     # eq. 3
    CD = k.CD_a2 * a2 + k.CD_a * alpha + k.CD_de2 * de * de + k.CD_de * de + k.CD_0  # eq. 3
    CM = k.CM_a2 * a2 + k.CM_a * alpha + k.CM_0 + k.ce * de                         # eq. 3
    T = ((k.b1 * Phi + k.b2) * _py_pow(alpha, 3.0) + (k.b3 * Phi + k.b4) * _py_pow(alpha, 2.0)
         + (k.b5 * Phi + k.b6) * alpha + (k.b7 * Phi + k.b8))                   # eqs. 2, 3
    qS = qbar * k.S
    M = k.zT * T + qS * k.cbar * CM                                                 # eq. 2
    sin_g = _sin(gamma)
    F1 = (k.zw1 * eta1_dot - k.w1sq * eta1 + (k.N1_a2 * a2 + k.N1_a * alpha + k.N1_0)
          - k.p1 * M / k.Iyy)                                                   # eqs. 1, 2
    F2 = (k.zw2 * eta2_dot - k.w2sq * eta2 + (k.N2_a2 * a2 + k.N2_a * alpha + k.N2_0)
          - k.p2 * M / k.Iyy)                                                   # eqs. 1, 2
    e1 = (F1 * k.k2 - k.k12 * F2) / k.det
    e2 = (k.k1 * F2 - k.k12 * F1) / k.det
    out[0] = (T * _cos(alpha) - qS * CD) / k.m - k.g * sin_g                        # eq. 1
    out[1] = (qS * CL + T * _sin(alpha)) / (k.m * V) - k.g * _cos(gamma) / V        # eq. 1
    out[2] = q
    out[3] = (M + k.p1 * e1 + k.p2 * e2) / k.Iyy                                    # eq. 1
    out[4] = V * sin_g                                                              # docs/spec.md, section 2
    out[5] = eta1_dot
    out[6] = e1
    out[7] = eta2_dot
    out[8] = e2
    out[9] = Phi_dot
    out[10] = k.zwe * Phi_dot - k.we2 * Phi + k.we2_in                              # eq. 5
    out[11] = (k.delta_e_in - de) / k.tau_e                                         # docs/spec.md, section 2
    return 0


cdef int _rescale(Constants* k, object c, object apply, object scaled_terms, double tau,
                  double p11, double p22, double p12) except -1:
    """Coefficients in force at stage time ``tau`` (``rescale`` of the reference)."""
    apply(c, tau)
    return _load_scaled(k, scaled_terms(c, p11, p22, p12))


cdef inline int _stage(const Constants* k, const double* xs, const double* slope, double w,
                       double* st, double* out) except -1:
    """``out = f(xs + w * slope)``, ``st`` the scratch state (one RK4 stage)."""
    cdef int j
    for j in range(12):
        st[j] = xs[j] + w * slope[j]
    return _f(k, st, out)


cdef class Processes:
    """Compiled twin of ``ScenarioProcesses.apply`` + ``model._scaled_terms``.

    Parameters
    ----------
    processes : hsvl1.scenario_processes.ScenarioProcesses
        The vehicle's processes (settings, geometry factors, the aerodynamic sample sequence).
    nominal : hsvl1.parameters.VehicleParameters
        The nominal coefficients the factors multiply (``Coefficients.scale``).
    """

    cdef bint aero, param
    cdef double corr, frac, T_sim, g_S, g_cbar, g_zT
    cdef double n_CL_a, n_CL_de, n_CD_a, n_CM_a, n_ce, n_m, n_Iyy, n_S, n_cbar, n_zT
    cdef object seq
    cdef double[:, ::1] samples
    cdef Py_ssize_t n_samples

    def __init__(self, object processes, object nominal):
        s = processes.settings
        self.aero = bool(s.aero_uncertainty)
        self.param = bool(s.parametric_variation)
        self.corr = s.aero_corr_time
        self.frac = s.mass_loss_fraction
        self.T_sim = s.T_sim
        self.g_S, self.g_cbar, self.g_zT = processes.geometry_factors
        self.n_CL_a, self.n_CL_de, self.n_CD_a = nominal.CL_a, nominal.CL_de, nominal.CD_a
        self.n_CM_a, self.n_ce, self.n_m, self.n_Iyy = (nominal.CM_a, nominal.ce, nominal.m,
                                                        nominal.Iyy)
        self.n_S, self.n_cbar, self.n_zT = nominal.S, nominal.cbar, nominal.zT
        self.seq = processes.aero_sequence
        self.n_samples = 0

    cdef int _fetch(self) except -1:
        """(Re-)read the drawn samples of the sequence (a ``(n, 5)`` float64 array)."""
        self.samples = self.seq.array
        self.n_samples = self.samples.shape[0]
        return 0

    cdef int _sample(self, Py_ssize_t j) except -1:
        """Make sure samples ``j`` and ``j + 1`` are drawn (the reference reads both)."""
        if j + 1 >= self.n_samples:
            self.seq[j]          # the reference's reads, in its order: draws as it would
            self.seq[j + 1]
            self._fetch()
        return 0

    cdef int _factors(self, double tau, double* e) except -1:
        """``e[0:5]`` = ``ScenarioProcesses.aero_factors(tau)`` (aerodynamic uncertainty on)."""
        cdef double u, w
        cdef Py_ssize_t j, i
        u = (0.0 if 0.0 > tau else tau) / self.corr     # max(t, 0.0) / aero_corr_time
        if isnan(u):
            raise ValueError("cannot convert float NaN to integer")
        if isinf(u):
            raise OverflowError("cannot convert float infinity to integer")
        j = <Py_ssize_t>floor(u)
        w = u - <double>j
        self._sample(j)
        for i in range(5):
            e[i] = self.samples[j, i] + w * (self.samples[j + 1, i] - self.samples[j, i])
        return 0

    def aero_factors(self, double t):
        """:meth:`hsvl1.scenario_processes.ScenarioProcesses.aero_factors` (same tuple)."""
        cdef double e[5]
        if not self.aero:
            return (1.0, 1.0, 1.0, 1.0, 1.0)
        self._fetch()
        self._factors(t, e)
        return (e[0], e[1], e[2], e[3], e[4])

    cdef int load(self, Constants* k, double tau, double p11, double p22, double p12) except -1:
        """``k``'s rescaled coefficients at stage time ``tau`` (``apply`` + ``_scaled_terms``)."""
        cdef double mi, Iyy, k1, k2, k12
        cdef double e[5]
        if self.aero:                                       # ScenarioProcesses.aero_factors
            self._factors(tau, e)
        else:
            e[0] = e[1] = e[2] = e[3] = e[4] = 1.0
        mi = (1.0 - self.frac * tau / self.T_sim) if self.param else 1.0  # mass_inertia_factor
        k.CL_a = e[0] * self.n_CL_a                         # Coefficients.scale
        k.CL_de = e[1] * self.n_CL_de
        k.CD_a = e[2] * self.n_CD_a
        k.CM_a = e[3] * self.n_CM_a
        k.ce = e[4] * self.n_ce
        k.m = mi * self.n_m
        Iyy = mi * self.n_Iyy
        k.Iyy = Iyy
        k.S = self.g_S * self.n_S
        k.cbar = self.g_cbar * self.n_cbar
        k.zT = self.g_zT * self.n_zT
        k1 = 1.0 + p11 / Iyy                                # model._scaled_terms, eq. 1
        k2 = 1.0 + p22 / Iyy
        k12 = p12 / Iyy
        k.k1, k.k2, k.k12 = k1, k2, k12
        k.det = k1 * k2 - k12 * k12
        return 0


def rk4_hold(list x, double Phi_in, double delta_e_in, object c, double t, double h,
             int substeps, object apply, object scaled_terms):
    """Compiled :func:`hsvl1.model.rk4_hold_python` (same arguments, plus ``scaled_terms``,
    which is :func:`hsvl1.model._scaled_terms`, passed in so that it has one definition)."""
    return _integrate(x, Phi_in, delta_e_in, c, t, h, substeps, apply, scaled_terms, None)


def rk4_hold_processes(list x, double Phi_in, double delta_e_in, object c, double t, double h,
                       int substeps, Processes processes, object scaled_terms):
    """:func:`rk4_hold` with ``apply`` the ``ScenarioProcesses.apply`` that ``processes`` was made
    from, the coefficients of every stage computed by ``processes`` in C (no callback; ``c`` is
    only read, not rescaled)."""
    if processes is None:
        raise TypeError("rk4_hold_processes needs a Processes instance")
    return _integrate(x, Phi_in, delta_e_in, c, t, h, substeps, None, scaled_terms, processes)


cdef class Integrator:
    """:func:`rk4_hold` (``apply=None``) or :func:`rk4_hold_processes` for one vehicle's
    coefficients ``c``, whose never-rescaled entries (and the constants derived from them) are
    read once, here, instead of at every call: the same operations on the same values, so the
    same result bit for bit. For a :class:`hsvl1.vehicle.Vehicle`, whose scenario processes
    rescale only the entries :func:`hsvl1.model._scaled_terms` returns (re-read every call, or
    computed per stage by ``processes``).

    Parameters
    ----------
    c : hsvl1.model.Coefficients
    scaled_terms : callable
        :func:`hsvl1.model._scaled_terms`.
    processes : Processes or None
        The compiled processes (time-varying coefficients), ``None`` for constant ones.
    """

    cdef Constants k
    cdef Constants prepared
    cdef double p11, p22, p12, we
    cdef object c, scaled_terms
    cdef Processes proc

    def __init__(self, object c, object scaled_terms, Processes processes=None):
        cdef double p[4]
        _load_constants(&self.k, c, p)
        self.p11, self.p22, self.p12, self.we = p[0], p[1], p[2], p[3]
        self.c = c
        self.scaled_terms = scaled_terms
        self.proc = processes

    def step(self, list x, double Phi_in, double delta_e_in, double t, double h, int substeps):
        """``rk4_hold(x, Phi_in, delta_e_in, c, t, h, substeps, None, scaled_terms)``, or
        ``rk4_hold_processes(..., processes, scaled_terms)`` (same result and exceptions)."""
        self.k.we2_in = self.we * self.we * Phi_in
        self.k.delta_e_in = delta_e_in
        return _run(&self.k, x, self.c, t, h, substeps, None, self.scaled_terms, self.proc,
                    self.p11, self.p22, self.p12)

    def c_api(self):
        """``(prepare, step, ctx, factors, factors_ctx)`` as addresses: the C functions of
        :meth:`step` on C arrays (``prepare`` before the first of a series of steps, see
        :func:`_integrator_prepare`) and this integrator, the C function of
        ``Processes.aero_factors`` and the compiled processes (``0, 0`` without). Valid while
        this object lives."""
        cdef uintptr_t f = 0, fc = 0
        if self.proc is not None:
            f = <uintptr_t>&_processes_factors
            fc = <uintptr_t><void*>self.proc
        return (<uintptr_t>&_integrator_prepare, <uintptr_t>&_integrator_step,
                <uintptr_t><void*>self, f, fc)


cdef int _load_constants(Constants* k, object c, double* p) except -1:
    """``k``'s coefficients that no scenario process rescales, and the constants derived from
    them, read from ``c``; ``p`` = ``[psi1 psi1, psi2 psi2, psi1 psi2, omega_e]``."""
    cdef double we
    k.rho0, k.h0, k.hs, k.g = c.rho0, c.h0, c.hs, c.g
    k.CL_0, k.CD_a2, k.CD_de2, k.CD_de, k.CD_0 = c.CL_0, c.CD_a2, c.CD_de2, c.CD_de, c.CD_0
    k.CM_a2, k.CM_0 = c.CM_a2, c.CM_0
    k.b1, k.b2, k.b3, k.b4 = c.beta1, c.beta2, c.beta3, c.beta4
    k.b5, k.b6, k.b7, k.b8 = c.beta5, c.beta6, c.beta7, c.beta8
    k.p1, k.p2 = c.psi1, c.psi2
    p[0] = k.p1 * k.p1
    p[1] = k.p2 * k.p2
    p[2] = k.p1 * k.p2
    k.zw1 = -2.0 * <double>c.zeta1 * <double>c.omega1
    k.zw2 = -2.0 * <double>c.zeta2 * <double>c.omega2
    k.w1sq = _py_pow(c.omega1, 2.0)
    k.w2sq = _py_pow(c.omega2, 2.0)
    k.N1_a2, k.N1_a, k.N1_0 = c.N1_a2, c.N1_a, c.N1_0
    k.N2_a2, k.N2_a, k.N2_0 = c.N2_a2, c.N2_a, c.N2_0
    we = c.omega_e
    p[3] = we
    k.zwe = -2.0 * <double>c.zeta_e * we
    k.we2 = we * we
    k.tau_e = c.tau_e
    return 0


cdef list _integrate(list x, double Phi_in, double delta_e_in, object c, double t, double h,
                     int substeps, object apply, object scaled_terms, Processes proc):
    """The RK4 of :func:`hsvl1.model.rk4_hold_python`; the stage coefficients from ``apply``
    (callback), ``proc`` (compiled processes) or neither (constant)."""
    cdef Constants k
    cdef double p[4]
    _load_constants(&k, c, p)
    k.we2_in = p[3] * p[3] * Phi_in
    k.delta_e_in = delta_e_in
    return _run(&k, x, c, t, h, substeps, apply, scaled_terms, proc, p[0], p[1], p[2])


cdef int _prelude(Constants* k, object c, object scaled_terms, Processes proc, double p11,
                  double p22, double p12) except -1:
    """What :func:`_run` does before the substeps: the compiled processes' samples re-read, or
    the constant run's rescaled coefficients loaded once."""
    if proc is not None:
        proc._fetch()
    else:
        _load_scaled(k, scaled_terms(c, p11, p22, p12))
    return 0


cdef int _substeps(Constants* kp, double* xs, object c, double t, double h, int substeps,
                   object apply, object scaled_terms, Processes proc, double p11, double p22,
                   double p12) except -1:
    """The RK4 substeps of :func:`_integrate` on the state ``xs`` (updated in place; on an
    exception it is partly updated: the callers integrate a copy), ``kp`` the loaded constants
    (the stage coefficients are written into it)."""
    cdef double st[12]
    cdef double a[12]
    cdef double b[12]
    cdef double cc[12]
    cdef double d[12]
    cdef double dt, half, sixth, ts
    cdef int i, j
    cdef bint varying = apply is not None
    cdef bint compiled = proc is not None
    dt = h / substeps
    half = 0.5 * dt
    sixth = dt / 6.0
    for i in range(substeps):
        ts = t + i * dt
        if compiled:
            proc.load(kp, ts, p11, p22, p12)
        elif varying:
            _rescale(kp, c, apply, scaled_terms, ts, p11, p22, p12)
        _f(kp, xs, a)
        if compiled:
            proc.load(kp, ts + half, p11, p22, p12)
        elif varying:
            _rescale(kp, c, apply, scaled_terms, ts + half, p11, p22, p12)
        _stage(kp, xs, a, half, st, b)
        if compiled:
            proc.load(kp, ts + half, p11, p22, p12)
        elif varying:
            _rescale(kp, c, apply, scaled_terms, ts + half, p11, p22, p12)
        _stage(kp, xs, b, half, st, cc)
        if compiled:
            proc.load(kp, ts + dt, p11, p22, p12)
        elif varying:
            _rescale(kp, c, apply, scaled_terms, ts + dt, p11, p22, p12)
        _stage(kp, xs, cc, dt, st, d)
        for j in range(12):
            xs[j] = xs[j] + sixth * (a[j] + 2.0 * b[j] + 2.0 * cc[j] + d[j])
    return 0


cdef list _run(Constants* kp, list x, object c, double t, double h, int substeps, object apply,
               object scaled_terms, Processes proc, double p11, double p22, double p12):
    """The substeps of :func:`_integrate` from the loaded constants ``kp`` (not changed: the
    stage coefficients go into a copy)."""
    cdef Constants k = kp[0]
    cdef double xs[12]
    cdef int j
    _prelude(&k, c, scaled_terms, proc, p11, p22, p12)
    if len(x) != 12:
        raise ValueError(f"state must have 12 entries, got {len(x)}")
    for j in range(12):
        xs[j] = x[j]
    _substeps(&k, xs, c, t, h, substeps, apply, scaled_terms, proc, p11, p22, p12)
    return [xs[0], xs[1], xs[2], xs[3], xs[4], xs[5], xs[6], xs[7], xs[8], xs[9], xs[10],
            xs[11]]


# -- the C entry points of the vehicle's compiled step (hsvl1._processes_kernel) ---------------
# Passed as addresses (Integrator.c_api), as the two modules share no Cython declarations: an FMU
# bundles them under a per-build package name (build_fmus.py).
ctypedef int (*integrator_step_fn)(void* ctx, const double* x, double* out, double Phi_in,
                                   double delta_e_in, double t, double h,
                                   int substeps) except -1
ctypedef int (*factors_fn)(void* ctx, double t, double* e) except -1
ctypedef int (*prepare_fn)(void* ctx) except -1


cdef int _integrator_prepare(void* ctx) except -1:
    """What :meth:`Integrator.step` does before its substeps (``_prelude``), done once for the
    steps that follow until the next call: the compiled processes' samples re-read, or the
    rescaled coefficients of a constant run loaded (``c`` is not rescaled between steps: only
    ``Vehicle.initialize`` and ``set_state`` rescale it, and the callers prepare after those)."""
    cdef Integrator self = <Integrator>ctx
    self.prepared = self.k
    return _prelude(&self.prepared, self.c, self.scaled_terms, self.proc, self.p11, self.p22,
                    self.p12)


cdef int _integrator_step(void* ctx, const double* x, double* out, double Phi_in,
                          double delta_e_in, double t, double h, int substeps) except -1:
    """``out = Integrator.step(x, Phi_in, delta_e_in, t, h, substeps)`` on C arrays (``ctx`` an
    :class:`Integrator` prepared by :func:`_integrator_prepare`; the same operations on the same
    values, the same exceptions)."""
    cdef Integrator self = <Integrator>ctx
    cdef Constants k
    cdef int j
    self.k.we2_in = self.we * self.we * Phi_in
    self.k.delta_e_in = delta_e_in
    k = self.prepared
    k.we2_in = self.k.we2_in
    k.delta_e_in = delta_e_in
    for j in range(12):
        out[j] = x[j]
    return _substeps(&k, out, self.c, t, h, substeps, None, self.scaled_terms, self.proc,
                     self.p11, self.p22, self.p12)


cdef int _processes_factors(void* ctx, double t, double* e) except -1:
    """``e[0:5] = Processes.aero_factors(t)`` (``ctx`` a :class:`Processes` with the aerodynamic
    uncertainty on, its samples fetched by :func:`_integrator_prepare`: every sample drawn since
    is fetched where it is drawn, ``Processes._sample``)."""
    cdef Processes self = <Processes>ctx
    return self._factors(t, e)


# -- the trim residual (hsvl1.trim.solve_trim) ---------------------------------------------------

cdef class TrimResidual:
    """Compiled twin of the residual :func:`hsvl1.trim.solve_trim` solves: ``z = (alpha, Phi,
    delta_e)`` -> ``[V', gamma', q']`` of :func:`hsvl1.model.derivatives` at
    :func:`hsvl1.trim.trim_state` (seed eqs. 1-5, docs/spec.md, section 2), at one condition
    ``(V, h, gamma)`` with the coefficients ``c`` (read once, here: the solver calls the residual
    some twenty times per trim).

    Bit-identical to the Python residual: :func:`hsvl1.model.forces`,
    :func:`hsvl1.trim.trim_state`, :func:`hsvl1.model.derivatives` and
    :func:`hsvl1.model.pitch_and_modal_accelerations` written out in their order on C doubles
    (``**`` as CPython's ``float_pow``, the libm ``exp``, ``sin``, ``cos`` with :mod:`math`'s
    exceptions, in the order the reference meets them); what the residual does not return and
    cannot raise (lift and drag of the trim state, ``Phi''``) is left out.
    ``tests/core/test_trim_kernel.py`` checks the identity and the exceptions.
    """

    cdef double V, h, gamma
    cdef double rho0, h0, hs, g, CL_a, CL_de, CL_0, CD_a2, CD_a, CD_de2, CD_de, CD_0
    cdef double CM_a2, CM_a, CM_0, ce, b1, b2, b3, b4, b5, b6, b7, b8
    cdef double S, cbar, zT, m, Iyy, psi1, psi2, zeta1, omega1, zeta2, omega2
    cdef double N1_a2, N1_a, N1_0, N2_a2, N2_a, N2_0

    def __init__(self, double V, double h, double gamma, object c):
        self.V, self.h, self.gamma = V, h, gamma
        self.rho0, self.h0, self.hs, self.g = c.rho0, c.h0, c.hs, c.g
        self.CL_a, self.CL_de, self.CL_0 = c.CL_a, c.CL_de, c.CL_0
        self.CD_a2, self.CD_a, self.CD_de2, self.CD_de, self.CD_0 = (c.CD_a2, c.CD_a, c.CD_de2,
                                                                     c.CD_de, c.CD_0)
        self.CM_a2, self.CM_a, self.CM_0, self.ce = c.CM_a2, c.CM_a, c.CM_0, c.ce
        self.b1, self.b2, self.b3, self.b4 = c.beta1, c.beta2, c.beta3, c.beta4
        self.b5, self.b6, self.b7, self.b8 = c.beta5, c.beta6, c.beta7, c.beta8
        self.S, self.cbar, self.zT, self.m, self.Iyy = c.S, c.cbar, c.zT, c.m, c.Iyy
        self.psi1, self.psi2 = c.psi1, c.psi2
        self.zeta1, self.omega1, self.zeta2, self.omega2 = c.zeta1, c.omega1, c.zeta2, c.omega2
        self.N1_a2, self.N1_a, self.N1_0 = c.N1_a2, c.N1_a, c.N1_0
        self.N2_a2, self.N2_a, self.N2_0 = c.N2_a2, c.N2_a, c.N2_0

    cdef int _forces(self, double alpha, double Phi, double de, double* out) except -1:
        """``out = (T, L, D, M, N1, N2)`` of :func:`hsvl1.model.forces` at ``(V, h)``."""
        cdef double qbar, a2, CL, CD, CM, T
        qbar = 0.5 * (self.rho0 * _exp(-(self.h - self.h0) / self.hs)) * self.V * self.V  # eq. 4
        a2 = alpha * alpha
        CL = self.CL_a * alpha + self.CL_de * de + self.CL_0                            # eq. 3
        CD = (self.CD_a2 * a2 + self.CD_a * alpha + self.CD_de2 * de * de
              + self.CD_de * de + self.CD_0)                                           # eq. 3
        CM = self.CM_a2 * a2 + self.CM_a * alpha + self.CM_0 + self.ce * de             # eq. 3
        T = ((self.b1 * Phi + self.b2) * _py_pow(alpha, 3.0)
             + (self.b3 * Phi + self.b4) * _py_pow(alpha, 2.0)
             + (self.b5 * Phi + self.b6) * alpha + (self.b7 * Phi + self.b8))          # eq. 2
        out[0] = T
        out[1] = qbar * self.S * CL                                                     # eq. 2
        out[2] = qbar * self.S * CD                                                     # eq. 2
        out[3] = self.zT * T + qbar * self.S * self.cbar * CM                           # eq. 2
        out[4] = self.N1_a2 * a2 + self.N1_a * alpha + self.N1_0                        # eq. 2
        out[5] = self.N2_a2 * a2 + self.N2_a * alpha + self.N2_0                        # eq. 2
        return 0

    cdef int residual(self, double alpha, double Phi, double de, double* r) except -1:
        """``r = [V', gamma', q']`` (see the class docstring)."""
        cdef double f[6]
        cdef double eta1, eta2, theta, a, m, sin_g, cos_g, Iyy, p1, p2, k1, k2, k12
        cdef double F1, F2, det, eta1_dd, eta2_dd, M, N1, N2
        cdef double V = self.V, gamma = self.gamma
        # trim_state: the modes at static equilibrium with M of the guess
        self._forces(alpha, Phi, de, f)
        eta1 = (f[4] - self.psi1 * f[3] / self.Iyy) / _py_pow(self.omega1, 2.0)
        eta2 = (f[5] - self.psi2 * f[3] / self.Iyy) / _py_pow(self.omega2, 2.0)
        theta = alpha + gamma
        # derivatives of x = [V, gamma, theta, 0, h, eta1, 0, eta2, 0, Phi, 0, de]
        a = theta - gamma
        self._forces(a, Phi, de, f)
        M, N1, N2 = f[3], f[4], f[5]
        m = self.m
        sin_g = _sin(gamma)
        cos_g = _cos(gamma)
        r[0] = (f[0] * _cos(a) - f[2]) / m - self.g * sin_g                             # eq. 1
        r[1] = (f[1] + f[0] * _sin(a)) / (m * V) - self.g * cos_g / V                   # eq. 1
        Iyy = self.Iyy                                    # pitch_and_modal_accelerations, eq. 1
        p1 = self.psi1
        p2 = self.psi2
        k1 = 1.0 + p1 * p1 / Iyy
        k2 = 1.0 + p2 * p2 / Iyy
        k12 = p1 * p2 / Iyy
        F1 = (-2.0 * self.zeta1 * self.omega1 * 0.0 - _py_pow(self.omega1, 2.0) * eta1 + N1
              - p1 * M / Iyy)
        F2 = (-2.0 * self.zeta2 * self.omega2 * 0.0 - _py_pow(self.omega2, 2.0) * eta2 + N2
              - p2 * M / Iyy)
        det = k1 * k2 - k12 * k12
        eta1_dd = (F1 * k2 - k12 * F2) / det
        eta2_dd = (k1 * F2 - k12 * F1) / det
        r[2] = (M + p1 * eta1_dd + p2 * eta2_dd) / Iyy                                  # eq. 1
        return 0

    def __call__(self, z):
        """The residual at ``z = (alpha, Phi, delta_e)`` as a float64 array of 3."""
        cdef double r[3]
        alpha, Phi, de = (float(v) for v in z)
        self.residual(alpha, Phi, de, r)
        # numpy imported here, not at module import: the kernels an FMU carries for other
        # interpreters must import where numpy is absent (tests/fmu/test_fmu_kernels_other_pythons.py)
        import numpy
        return numpy.array([r[0], r[1], r[2]])

# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=False
"""Compiled twin of :meth:`hsvl1.l1_blocks._L1Block.do_step` for the three augmenters.

One module for the three blocks: they share the scalar loop (:class:`hsvl1.l1_law.ScalarL1Loop`,
eqs. 17-20) and the saturation hedge (:class:`hsvl1.l1_hedge.SaturationHedge`, design.md S1-S5),
and differ only in the input gain ``b(t)`` (Appendix), the deficit they read and the outputs they
form; every mode is covered: the standard and the modified (accumulator) law, the filter of order
1 or 2, ``saturation_aware`` with and without the reference hedge, and the velocity block's
allocation S6-S7.

Bit-identical to the reference: every expression is the reference's, in its order, on C doubles
(Cython emits fully parenthesized C; the build passes ``-ffp-contract=off`` so that no fused
multiply-add is formed, and ``-fno-builtin-pow`` so that ``pow(V, 2.0)`` stays the libm call
CPython's ``V ** 2`` makes); ``exp``, ``cos``, ``sin`` are the libm functions :mod:`math` calls.

The state stays where the reference keeps it (the block's, the loop's and the hedge's attributes):
:meth:`L1Kernel.step` reads it there and writes it back, so ``get_state``/``set_state`` and the
attributes keep their meaning. Whatever would make the reference refuse the step or raise (a wrong
step size, a non-finite input, an unusable ``b(t)``, an overflowing density, a zero ``Phi``, an
input row of another length) is detected before anything is written: ``step`` then returns False
and the block runs the reference. The step itself runs on a C copy of that state
(:meth:`L1Kernel.load`, written back by ``store``): the Python :meth:`L1Kernel.step` loads, steps
and stores every call, a compiled master loop (``hsvl1/_unit_kernel.pxi``,
:meth:`L1Kernel.capsule`) once per chunk. ``tests/core/test_block_kernels.py`` checks the
identity.
"""

include "_rows.pxi"
include "_unit_kernel.pxi"

from libc.math cimport cos, exp, fabs, isinf, isnan, pow, sin

#: ``channel``: which augmenter (hsvl1.l1_blocks)
DEF VELOCITY = 0
DEF FLIGHT_PATH = 1
DEF PITCH = 2


cdef inline bint _exp(double x, double* r):
    """``r = math.exp(x)``; False where :func:`math.exp` raises (overflow of a finite ``x``)."""
    r[0] = exp(x)
    return not (isinf(r[0]) and not isinf(x) and not isnan(x))


cdef inline bint _square(double x, double* r):
    """``r = x ** 2`` as CPython's ``float_pow`` computes it (finite ``x``); False where it
    raises (overflow)."""
    if x == 0.0:
        r[0] = 0.0
        return True
    x = fabs(x)                 # float_pow: |x| for a negative base, even exponent: no negation
    if x == 1.0:
        r[0] = 1.0
        return True
    r[0] = pow(x, 2.0)
    return not isinf(r[0])


cdef inline double _clip_deficit(double command, double low, double high):
    """:func:`hsvl1.l1_hedge.clip_deficit` (S1)."""
    if command > high:
        return high - command
    if command < low:
        return low - command
    return 0.0


cdef class L1Kernel:
    """The per-step computation of one augmenter (``block``), its constants read at build.

    Parameters
    ----------
    block : hsvl1.l1_blocks.L1Velocity, L1FlightPath or L1Pitch
        The block (built: its loop, hedge and parameters in place).
    channel : int
        0 velocity, 1 flight path, 2 pitch.
    nominal : hsvl1.parameters.VehicleParameters
        The nominal parameters of ``b(t)`` and of the allocation.
    """

    cdef object block, loop, hedge
    cdef int channel, n
    cdef Py_ssize_t n_inputs
    cdef bint acc, aware, hedge_ref
    cdef double T_s, h_tol
    cdef double e, gamma_T, neg_e, neg_A_m, omega_0
    cdef double C0, C1, CA0, CA1, A00, A01, A10, A11, B0, B1
    cdef double beta1, beta2, beta3, beta4, beta5, beta6, beta7, beta8
    cdef double m, S, cbar, ce, Iyy, zT, CL_a, rho0, h0, hs
    cdef double Phi_min, Phi_max, de_max, gain, onset, g_pre
    # the C state between load and store (the attributes the reference keeps it in)
    cdef bint latched, have_prev, loaded, dirty
    cdef double y0, theta0, x_hat, z0, z1, h_acc, x_tilde, sigma_hat, u, u_rate
    cdef double allocation, theta_h, x_h, Phi_prev
    cdef object k_next
    cdef Py_ssize_t k_steps
    cdef double out[4]
    cdef Py_ssize_t n_out
    cdef UnitKernel api

    def __init__(self, object block, int channel, object nominal):
        loop = block.loop
        self.block = block
        self.loop = loop
        self.hedge = block.hedge
        self.channel = channel
        self.n = loop.n
        if self.n not in (1, 2):
            raise ValueError("the compiled L1 loop has filters of order 1 or 2 only")
        self.n_inputs = len(block.INPUTS)
        self.acc = loop.use_accumulator
        self.aware = block.hedge is not None
        self.hedge_ref = self.aware and block.hedge.hedge_reference
        self.T_s = block.T_s
        self.h_tol = block._h_tol
        fast = loop._fast
        self.e, self.gamma_T, self.neg_e, self.neg_A_m, self.omega_0 = fast[:5]
        if self.n == 2:
            (self.C0, self.C1, self.CA0, self.CA1, self.A00, self.A01, self.A10, self.A11,
             self.B0, self.B1) = fast[5:]
        else:
            self.C0, self.CA0, self.A00, self.B0 = fast[5:]
        c = nominal
        self.beta1, self.beta2, self.beta3, self.beta4 = c.beta1, c.beta2, c.beta3, c.beta4
        self.beta5, self.beta6, self.beta7, self.beta8 = c.beta5, c.beta6, c.beta7, c.beta8
        self.m, self.S, self.cbar, self.ce, self.Iyy, self.zT = c.m, c.S, c.cbar, c.ce, c.Iyy, c.zT
        self.CL_a, self.rho0, self.h0, self.hs = c.CL_a, c.rho0, c.h0, c.hs
        p = block.parameters
        if channel == VELOCITY:
            self.Phi_min, self.Phi_max = p["Phi_min"], p["Phi_max"]
            self.de_max, self.gain = p["delta_e_max"], p["allocation_gain"]
            self.onset, self.g_pre = p["allocation_onset"], p["preemptive_gain"]
        elif channel == PITCH:
            self.de_max = p["delta_e_max"]
        self.n_out = len(block.OUTPUTS)
        self.loaded = False
        self.dirty = False
        self.api.ctx = <void*>self
        self.api.load = _load
        self.api.store = _store
        self.api.step = _step
        self.api.n_in = self.n_inputs
        self.api.n_out = self.n_out

    def capsule(self):
        """The :data:`CAPSULE_NAME` capsule of this kernel (``hsvl1/_unit_kernel.pxi``)."""
        return unit_capsule(&self.api)

    cdef int load(self) except -1:
        """The state a step reads, from the block's, the loop's and the hedge's attributes."""
        cdef object block = self.block, loop = self.loop, hedge = self.hedge
        self.loaded = False
        self.dirty = False
        py_y0 = block.y0
        self.latched = py_y0 is not None
        if self.latched:
            self.y0 = py_y0
            if self.channel == FLIGHT_PATH:
                self.theta0 = block.theta0
        self.x_hat = loop.x_hat
        z = loop.z
        if len(z) != self.n:
            return 0
        self.z0 = z[0]
        if self.n == 2:
            self.z1 = z[1]
        if self.acc:
            self.h_acc = loop.h_acc
        if self.aware:
            if self.channel == VELOCITY:
                self.allocation = block.allocation
            elif self.channel == FLIGHT_PATH:
                self.theta_h = block.theta_h
            self.x_h = hedge.x_h
            prev = hedge.Phi_prev
            self.have_prev = prev is not None
            if self.have_prev:
                self.Phi_prev = prev
        self.k_next = block.k_next
        self.k_steps = 0
        self.loaded = True
        return 0

    cdef int store(self) except -1:
        """What the C steps since :meth:`load` changed, written where the reference keeps it."""
        cdef object block = self.block, loop = self.loop, hedge = self.hedge
        cdef Py_ssize_t i
        if not self.dirty:
            return 0
        block.y0 = self.y0
        if self.channel == FLIGHT_PATH:
            block.theta0 = self.theta0
        if self.aware:
            if self.channel == VELOCITY:
                block.allocation = self.allocation
            elif self.channel == FLIGHT_PATH:
                block.theta_h = self.theta_h
            hedge.x_h = self.x_h
            hedge.Phi_prev = self.Phi_prev
        z = loop.z
        z[0] = self.z0
        if self.n == 2:
            z[1] = self.z1
        loop.x_tilde = self.x_tilde
        loop.h_acc = self.h_acc
        loop.sigma_hat = self.sigma_hat
        loop.x_hat = self.x_hat
        loop.u = self.u
        loop.u_rate = self.u_rate
        block._out = [self.out[i] for i in range(self.n_out)]
        block.k_next = self.k_next + self.k_steps
        self.k_next = block.k_next
        self.k_steps = 0
        self.dirty = False
        return 0

    # -- b(t), Appendix; False where the reference's b is not usable (or raises) -----------------
    cdef bint _qbar(self, double V, double h, double* qbar):
        """``hsvl1.model.dynamic_pressure(V, h)`` (eq. 4)."""
        cdef double r
        if not _exp(-(h - self.h0) / self.hs, &r):
            return False
        qbar[0] = 0.5 * (self.rho0 * r) * V * V
        return True

    cdef bint _b(self, const double* x, double* b):
        cdef double alpha, a2, T_Phi, C3, C2, C1, C0, T, T_a, qbar, V
        if self.channel == VELOCITY:                 # l1_blocks.b_velocity
            alpha = x[2]
            a2 = alpha * alpha
            T_Phi = self.beta1 * a2 * alpha + self.beta3 * a2 + self.beta5 * alpha + self.beta7
            b[0] = T_Phi * cos(alpha) / self.m
        elif self.channel == FLIGHT_PATH:            # l1_blocks.b_flight_path
            V = x[2]
            alpha = x[3]
            a2 = alpha * alpha
            C3 = self.beta1 * x[5] + self.beta2
            C2 = self.beta3 * x[5] + self.beta4
            C1 = self.beta5 * x[5] + self.beta6
            C0 = self.beta7 * x[5] + self.beta8
            T = C3 * a2 * alpha + C2 * a2 + C1 * alpha + C0                 # eq. 2
            T_a = 3.0 * C3 * a2 + 2.0 * C2 * alpha + C1
            if not self._qbar(V, x[4], &qbar):                             # eq. 4
                return False
            if self.m * V == 0.0:
                return False
            b[0] = (T_a * sin(alpha) + T * cos(alpha) + qbar * self.S * self.CL_a) / (self.m * V)
        else:                                        # l1_blocks.b_pitch
            if not self._qbar(x[2], x[3], &qbar):                          # eq. 4
                return False
            b[0] = qbar * self.S * self.cbar * self.ce / self.Iyy
        return isfinite(b[0]) and b[0] != 0.0

    cdef bint _allocation(self, const double* x, double* alloc):
        """:meth:`hsvl1.l1_blocks.L1Velocity._allocation` (S6-S7); False where it raises."""
        cdef double de_c = x[6]
        cdef double excess, band, de_on, alpha, T_Phi, r, V2, qbar, M_de, M_Phi, a
        excess = -_clip_deficit(de_c, -self.de_max, self.de_max)                # S6
        band = 0.0
        if self.g_pre != 0.0:                                                   # S7
            de_on = self.de_max * self.onset
            band = -_clip_deficit(de_c, -de_on, de_on) - excess
        if (excess == 0.0 or self.gain == 0.0) and band == 0.0:
            alloc[0] = 0.0
            return True
        alpha = x[2]
        T_Phi = ((self.beta1 * alpha + self.beta3) * alpha + self.beta5) * alpha + self.beta7
        if not _exp(-(x[3] - self.h0) / self.hs, &r):                          # eq. 4
            return False
        if not _square(x[0], &V2):
            return False
        qbar = 0.5 * (self.rho0 * r) * V2
        M_de = qbar * self.S * self.cbar * self.ce                              # Appendix
        M_Phi = self.zT * T_Phi
        if not (isfinite(M_Phi) and M_Phi != 0.0):
            alloc[0] = 0.0
            return True
        a = self.gain * (M_de / M_Phi) * excess                                 # S6
        if band != 0.0:
            a = a + self.g_pre * (M_de / M_Phi) * band                          # S7
        alloc[0] = a
        return True

    cdef int cstep(self, double h, const double* x, double* y) except -1:
        """The step on the C state, inputs ``x``: 1 taken (outputs into ``y`` when not NULL), 0
        not handled (nothing changed; see the module docstring)."""
        cdef double b, Phi, y0, theta0, xm, r, x_hat, h_acc, x_tilde, sigma_hat, w_r, w
        cdef double z0, z1, u, u_rate, x_hat_next, nz0, nz1
        cdef double alloc = 0.0, deficit = 0.0, x_h = 0.0, theta_h = 0.0, d
        cdef bint latch
        cdef double Phi_prev = 0.0
        cdef double* out = self.out
        cdef Py_ssize_t i
        if not self.loaded:
            return 0
        if not (isfinite(h) and fabs(h - self.T_s) <= self.h_tol):
            return 0
        for i in range(self.n_inputs):
            if not isfinite(x[i]):
                return 0
        if not (x[0 if self.channel == VELOCITY else 2] > 0.0):      # V, the model's envelope
            return 0
        if not self._b(x, &b):
            return 0
        Phi = self.gamma_T * b                                                  # eq. 19
        if Phi == 0.0:
            return 0
        if self.aware and self.channel == VELOCITY:
            if not self._allocation(x, &alloc):
                return 0
        # -- nothing below refuses: read the state --------------------------------------------
        latch = not self.latched
        if latch:
            y0 = x[0]
            theta0 = x[0] + x[3]                                       # theta = gamma + alpha
        else:
            y0 = self.y0
            theta0 = self.theta0
        x_hat = self.x_hat
        if self.aware:                                    # beyond the paper: design.md S1-S5
            if self.channel == VELOCITY:
                deficit = self.allocation + _clip_deficit(x[5], self.Phi_min,
                                                          self.Phi_max)            # S1
            elif self.channel == FLIGHT_PATH:
                theta_h = self.theta_h
                if x[6] != 0.0 or theta_h != 0.0:                               # S5
                    theta_h = self.e * theta_h + self.gamma_T * x[6]
                deficit = theta_h
            else:
                deficit = _clip_deficit(x[4], -self.de_max, self.de_max)        # S1
            x_h = self.x_h
            if self.have_prev:                                                  # before_step
                Phi_prev = self.Phi_prev
                if deficit != 0.0:
                    d = Phi_prev * (self.omega_0 * deficit)
                    x_hat = x_hat + d                                           # S2
                    x_h = self.e * x_h + d                                      # S3
                elif x_h != 0.0:
                    x_h = self.e * x_h                                          # S3, no deficit
        # -- ScalarL1Loop.step(x - y0, r - y0 (+ x_h, S4), b), eqs. 17-20 ----------------------
        xm = x[0] - y0
        r = x[1] - y0
        if self.aware and self.hedge_ref and x_h != 0.0:
            r = r + x_h                                                         # S4
        x_tilde = x_hat - xm                                                    # eq. 18
        if self.acc:
            h_acc = -x_tilde + self.h_acc                                       # eq. 18
        else:
            h_acc = 0.0
        sigma_hat = (self.neg_e * x_tilde + h_acc) / Phi                        # eq. 18
        w_r = (self.neg_A_m / b) * r                                            # eq. 20
        if self.n == 2:
            z0 = self.z0
            z1 = self.z1
            u = 0.0 + self.C0 * z0 + self.C1 * z1                               # eq. 20
            u_rate = 0.0 + self.CA0 * z0 + self.CA1 * z1
            x_hat_next = self.e * x_hat + Phi * (self.omega_0 * u + sigma_hat)  # eq. 17
            w = sigma_hat - w_r
            nz0 = 0.0 + self.A00 * z0 + self.A01 * z1 + self.B0 * w
            nz1 = 0.0 + self.A10 * z0 + self.A11 * z1 + self.B1 * w
        else:
            z0 = self.z0
            u = 0.0 + self.C0 * z0                                              # eq. 20
            u_rate = 0.0 + self.CA0 * z0
            x_hat_next = self.e * x_hat + Phi * (self.omega_0 * u + sigma_hat)  # eq. 17
            w = sigma_hat - w_r
            nz0 = self.A00 * z0 + self.B0 * w
            nz1 = 0.0
        # -- the new state ----------------------------------------------------------------------
        if latch:
            self.latched = True
            self.y0 = y0
            if self.channel == FLIGHT_PATH:
                self.theta0 = theta0
        if self.aware:
            if self.channel == VELOCITY:
                self.allocation = alloc
            elif self.channel == FLIGHT_PATH:
                self.theta_h = theta_h
            self.x_h = x_h
            self.have_prev = True
            self.Phi_prev = self.gamma_T * b                                    # after_step
        self.z0 = nz0
        if self.n == 2:
            self.z1 = nz1
        self.x_tilde = x_tilde
        self.h_acc = h_acc
        self.sigma_hat = sigma_hat
        self.x_hat = x_hat_next
        self.u = u
        self.u_rate = u_rate
        if self.channel == VELOCITY:
            out[0] = u + alloc if self.aware else u                             # S6
            out[1] = y0 + x_hat
            out[2] = sigma_hat
        elif self.channel == FLIGHT_PATH:
            out[0] = theta0 + u
            out[1] = u_rate
            out[2] = y0 + x_hat
            out[3] = sigma_hat
        else:
            out[0] = u
            out[1] = y0 + x_hat
            out[2] = sigma_hat
            out[3] = x_h if self.aware else 0.0
        if y != NULL:
            for i in range(self.n_out):
                y[i] = out[i]
        self.k_steps += 1
        self.dirty = True
        return 1

    def step(self, double h, object inputs):
        """``do_step(t, h, inputs)`` of the block; False (nothing changed) where the reference
        is to run instead (see the module docstring)."""
        cdef double x[7]
        if not read_row(inputs, x, self.n_inputs):
            return False
        self.load()
        if not self.cstep(h, x, NULL):
            self.loaded = False
            return False
        self.store()
        self.loaded = False
        return True


cdef int _load(void* ctx) except -1:
    return (<L1Kernel>ctx).load()


cdef int _store(void* ctx) except -1:
    return (<L1Kernel>ctx).store()


cdef int _step(void* ctx, double t, double h, const double* u, double* y) except -1:
    return (<L1Kernel>ctx).cstep(h, u, y)

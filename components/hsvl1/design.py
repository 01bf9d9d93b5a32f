"""The design numbers of the baseline and the three L1 augmenters (the one place they live).

The block parameters' start values (:mod:`hsvl1.baseline`, :mod:`hsvl1.l1_blocks`) come from here.
This module imports nothing from the package (no import cycle with :mod:`hsvl1.baseline`,
:mod:`hsvl1.l1_blocks`, :mod:`hsvl1.l1_norm`, which read it); the design report that evaluates
these numbers is :mod:`cosim.study.design_report` (report layer).
"""

from __future__ import annotations

#: Closed-loop poles of the 4-state baseline model A_hv - B_hv K (eq. 10) [1/s].
BASELINE_POLES: tuple[complex, ...] = (-3.0, -3.6, -1.5, -0.1)

#: Adaptation sample period (seed 3.2.2: 100 Hz) [s].
T_S = 0.01

#: Velocity loop (state V, control Phi_a): D(s) = 1/s, C(s) = omega_0 k/(s + omega_0 k).
#: k = 8 (was 12): with m -25 % (scenario IV box) k = 12 destabilized the engine mode (14 rad/s).
VELOCITY = {"A_m": -5.0, "k": 8.0, "omega_0": 1.0}
#: Flight-path loop (state gamma, control theta_c): D(s) = omega_f/(s (s + omega_f)).
#: k = 0.3 keeps the gamma/pitch cascade stable with the elevator at 50 % and 3-sigma aero (CM_a
#: +30 %, c_e -30 %); A_m = -1.2 restores the ideal tracking lost by the lower k.
FLIGHT_PATH = {"A_m": -1.2, "k": 0.3, "omega_0": 1.0, "omega_f": 6.0}
#: Pitch-rate loop (state q, control delta_e_a): D(s) = omega_f/(s (s + omega_f)) [omega_f in
#: rad/s]. The roll-off at 10 rad/s attenuates the proportional path at the first bending mode (21
#: rad/s), which allows k = 8 (with D = 1/s the off-nominal limit was k of about 1.5-2).
PITCH = {"A_m": -8.0, "k": 8.0, "omega_0": 1.0, "omega_f": 10.0}

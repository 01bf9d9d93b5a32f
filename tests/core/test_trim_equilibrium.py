"""The trim is an equilibrium of the paper's equations, checked independently of the model code.

The equations of motion are written out here from the paper (seed eqs. 1-5) and evaluated with the
parameters read straight from ``components/hsvl1/data/parameters.toml``, without
:mod:`hsvl1.model`: a wrong term in the model's force fits moves the trim that
:func:`hsvl1.trim.solve_trim` finds (it zeroes the model's own derivatives), and this check then
sees a non-zero residual of the paper's equations. At a trimmed equilibrium (``q = 0``, modes and
engine at rest) eq. 1 reduces to::

    T cos(alpha) - D - m g sin(gamma) = 0           (V' = 0)
    L + T sin(alpha) - m g cos(gamma) = 0           (gamma' = 0)
    M = 0                                           (q' = 0, eta_i'' = 0)
    omega_i^2 eta_i = N_i - psi_i M / Iyy           (eta_i'' = 0)
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from hsvl1.parameters import CruiseCondition, VehicleParameters
from hsvl1.trim import solve_trim
from hsvl1.vehicle import Vehicle

TOML = Path(__file__).resolve().parents[2] / "components" / "hsvl1" / "data" / "parameters.toml"


def _paper_parameters() -> dict[str, float]:
    """Every ``value`` of ``parameters.toml``, by name (all sections flattened)."""
    with open(TOML, "rb") as stream:
        raw = tomllib.load(stream)
    return {name: float(entry["value"]) for section in raw.values()
            for name, entry in section.items()}


P = _paper_parameters()


def _paper_forces(V: float, alpha: float, h: float, Phi: float, de: float
                  ) -> tuple[float, float, float, float, float, float]:
    """``(T, L, D, M, N1, N2)`` of seed eqs. 2-4, typed in from the paper."""
    rho = P["rho0"] * math.exp(-(h - P["h0"]) / P["hs"])                       # eq. 4
    qbar = 0.5 * rho * V ** 2
    CL = P["CL_a"] * alpha + P["CL_de"] * de + P["CL_0"]                        # eq. 3
    CD = (P["CD_a2"] * alpha ** 2 + P["CD_a"] * alpha + P["CD_de2"] * de ** 2
          + P["CD_de"] * de + P["CD_0"])                                        # eq. 3
    CM_alpha = P["CM_a2"] * alpha ** 2 + P["CM_a"] * alpha + P["CM_0"]          # eq. 3
    CM_de = P["ce"] * de                                                        # eq. 3
    CT3 = P["beta1"] * Phi + P["beta2"]                                         # eq. 3
    CT2 = P["beta3"] * Phi + P["beta4"]
    CT1 = P["beta5"] * Phi + P["beta6"]
    CT0 = P["beta7"] * Phi + P["beta8"]
    T = CT3 * alpha ** 3 + CT2 * alpha ** 2 + CT1 * alpha + CT0                 # eq. 2
    L = qbar * P["S"] * CL                                                      # eq. 2
    D = qbar * P["S"] * CD                                                      # eq. 2
    M = P["zT"] * T + qbar * P["S"] * P["cbar"] * (CM_alpha + CM_de)            # eq. 2
    N1 = P["N1_a2"] * alpha ** 2 + P["N1_a"] * alpha + P["N1_0"]                # eq. 2
    N2 = P["N2_a2"] * alpha ** 2 + P["N2_a"] * alpha + P["N2_0"]                # eq. 2
    return T, L, D, M, N1, N2


@pytest.fixture(scope="module")
def trim():
    cc = CruiseCondition()
    assert (cc.V_init, cc.h_init, cc.gamma_init) == (P["V_init"], P["h_init"], P["gamma_init"])
    return solve_trim(cc.V_init, cc.h_init, cc.gamma_init, VehicleParameters.nominal())


def test_the_trim_balances_the_papers_equations(trim):
    """Residuals of eq. 1 at rest, in accelerations, from the paper's formulas: zero to 1e-9."""
    V, gamma, theta, q, h, eta1, eta1_dot, eta2, eta2_dot, Phi, Phi_dot, de = trim.state
    alpha = theta - gamma
    assert alpha == trim.alpha and Phi == trim.Phi and de == trim.delta_e
    assert (V, gamma, h) == (P["V_init"], P["gamma_init"], P["h_init"])
    assert q == 0.0 and eta1_dot == 0.0 and eta2_dot == 0.0 and Phi_dot == 0.0
    T, L, D, M, N1, N2 = _paper_forces(V, alpha, h, Phi, de)
    m, g, Iyy = P["m"], P["g"], P["Iyy"]
    V_dot = (T * math.cos(alpha) - D) / m - g * math.sin(gamma)                 # eq. 1
    gamma_dot = (L + T * math.sin(alpha)) / (m * V) - g * math.cos(gamma) / V   # eq. 1
    q_dot = M / Iyy                                                             # eq. 1, eta'' = 0
    assert abs(V_dot) < 1e-9, V_dot            # ft/s^2 (a drag or thrust term off: > 1e-3)
    assert abs(gamma_dot) < 1e-12, gamma_dot   # rad/s
    assert abs(q_dot) < 1e-12, q_dot           # rad/s^2
    # modes at static equilibrium (the modal rows of eq. 1 with eta'' = eta' = 0)
    assert eta1 == pytest.approx((N1 - P["psi1"] * M / Iyy) / P["omega1"] ** 2, rel=1e-12)
    assert eta2 == pytest.approx((N2 - P["psi2"] * M / Iyy) / P["omega2"] ** 2, rel=1e-12)


def test_each_force_term_of_the_trim_matters(trim):
    """The check above is sensitive: flipping the smallest drag term (C_D^de delta_e) or
    dropping the smallest thrust term (beta2 alpha^3) leaves a residual far above its bound."""
    V, alpha, h, Phi, de = P["V_init"], trim.alpha, P["h_init"], trim.Phi, trim.delta_e
    qbar = 0.5 * P["rho0"] * math.exp(-(h - P["h0"]) / P["hs"]) * V ** 2
    drag_term = qbar * P["S"] * P["CD_de"] * de / P["m"]
    thrust_term = P["beta2"] * alpha ** 3 * math.cos(alpha) / P["m"]
    assert abs(2.0 * drag_term) > 1e-3 and abs(thrust_term) > 1e-4
    T, L, D, M, N1, N2 = _paper_forces(V, alpha, h, Phi, de)
    assert T > 0.0 and L > 0.0 and D > 0.0 and N1 > 0.0 and N2 > 0.0


def test_trim_values_pinned(trim):
    """The nominal trim to 1e-9 relative (regression pin of the values the design is made at;
    the paper publishes no trim; ``results/design.md`` section 1 reports these values)."""
    expected = {"alpha": 0.028697717567476685, "Phi": 0.2680659383625667,
                "delta_e": 0.21885109158195146, "eta1": 1.5658561893622547,
                "eta2": 1.2292755228063217}
    for name, value in expected.items():
        assert getattr(trim, name) == pytest.approx(value, rel=1e-9), name


def test_the_vehicle_block_trims_to_the_same_equilibrium(trim):
    v = Vehicle()
    v.initialize([])
    assert v.calculated() == [trim.alpha, trim.Phi, trim.delta_e, trim.eta1, trim.eta2]
    assert tuple(v.state) == trim.state

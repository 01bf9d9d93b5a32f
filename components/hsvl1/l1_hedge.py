"""Saturation awareness of one scalar L1 loop: known-deficit predictor and pseudo-control hedge.

Beyond the paper (``docs/design-log.md``; ``results/design.md`` section "Saturation-aware
augmentation"). The paper's predictor (eq. 17) assumes that its own control ``u`` reached the plant.
When the total command that contains ``u`` is clipped by a known actuator limit, the part of ``u``
that was not applied is the *deficit*

    ``Delta_k = sat(c_k) - c_k``                                          (design.md, eq. S1)

(``c_k`` the total command held over ``[t_k, t_{k+1})``, ``sat`` the known limit; ``Delta = 0`` when
unsaturated). Two corrections use it, both exactly zero when ``Delta = 0``:

1. *Known-deficit predictor* (anti-windup of the adaptation): the predictor is driven by the
   control that was applied, ``u + Delta``, instead of ``u``:

       ``x^_{k+1} = e^{A_m T_s} x^_k + Phi_k (omega_0 (u_k + Delta_k) + sigma^_k)`` (eq. 17 with S1)

   so the prediction error ``x~`` and hence ``sigma^`` (eqs. 18-19) no longer absorb the missing
   deflection. The deficit of the interval ``[t_{k-1}, t_k)`` is known only at ``t_k`` (the
   command is formed after the augmenter ran); eq. 17 is linear in its input, so adding
   ``Phi_{k-1} omega_0 Delta_{k-1}`` to ``x^_k`` at ``t_k`` gives exactly the predictor driven by
   ``u + Delta`` (S2).
2. *Pseudo-control hedging* (Johnson & Calise): the response of the desired dynamics to the
   deficit alone,

       ``x_h,k = e^{A_m T_s} x_h,k-1 + Phi_{k-1} omega_0 Delta_{k-1}``            (S3)

   is the part of the predicted motion the plant could not follow; the reference seen by the
   control law (eq. 20) is moved by it, ``r_h = r + x_h`` (S4), so that the loop stops demanding
   what the actuator cannot give. ``x_h`` decays with the predictor pole ``A_m`` once the
   deficit vanishes, and is zero whenever no deficit has occurred.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .l1_law import ScalarL1Loop


class SaturationHedge:
    """Deficit bookkeeping of one :class:`~hsvl1.l1_law.ScalarL1Loop` (eqs. S2-S4 above).

    Parameters
    ----------
    loop : ScalarL1Loop
        The loop whose predictor is corrected (its ``e_AT``, ``gamma_T``, ``omega_0`` are used).
    hedge_reference : bool
        Apply the reference hedge S4 (pseudo-control hedging); ``False``: predictor only.
    """

    def __init__(self, loop: ScalarL1Loop, hedge_reference: bool = True) -> None:
        self.loop = loop
        self.hedge_reference = bool(hedge_reference)
        self.reset()

    def reset(self) -> None:
        """No deficit seen, no previous sample."""
        self.x_h = 0.0                  # hedge state S3
        self.Phi_prev: float | None = None   # Phi_{k-1} = A_m^-1 (e^{A_m T_s} - 1) b_{k-1}

    def before_step(self, deficit_prev: float) -> float:
        """Apply the deficit of ``[t_{k-1}, t_k)`` at ``t_k`` (S2, S3); return ``x_h,k``.

        Before the first sample (no previous interval) nothing is applied. With
        ``deficit_prev == 0`` the predictor is not touched (bit-identical to the paper law).
        """
        Phi_prev = self.Phi_prev
        if Phi_prev is None:
            return self.x_h
        loop = self.loop
        if deficit_prev != 0.0:
            d = Phi_prev * (loop.omega_0 * deficit_prev)
            loop.x_hat = loop.x_hat + d                                     # S2
            self.x_h = loop.e_AT * self.x_h + d                             # S3
        elif self.x_h != 0.0:
            self.x_h = loop.e_AT * self.x_h                                 # S3, no deficit
        return self.x_h

    def hedged_reference(self, r: float) -> float:
        """``r + x_h`` (S4) when hedging the reference and a hedge is present, else ``r``."""
        if self.hedge_reference and self.x_h != 0.0:
            return r + self.x_h
        return r

    def after_step(self, b: float) -> None:
        """Remember ``Phi_k`` of the sample just taken (input gain ``b_k``, eq. 19)."""
        self.Phi_prev = self.loop.gamma_T * b

    def get_state(self) -> dict[str, Any]:
        """Hedge state and ``Phi_{k-1}`` (JSON-serializable)."""
        return {"x_h": self.x_h, "Phi_prev": self.Phi_prev}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`get_state`."""
        self.x_h = float(state["x_h"])
        p = state["Phi_prev"]
        self.Phi_prev = None if p is None else float(p)


def clip_deficit(command: float, low: float, high: float) -> float:
    """``sat(c) - c`` for the limits ``[low, high]`` (S1): ``0.0`` inside the limits."""
    if command > high:
        return high - command
    if command < low:
        return low - command
    return 0.0

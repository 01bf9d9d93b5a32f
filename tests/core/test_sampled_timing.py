"""Sampled blocks use the inputs of the current sample: no lag, no feedthrough beyond the declared.

Timing convention (:mod:`hsvl1.block`): ``do_step(t_k, h, inputs(t_k))`` leaves the outputs held
over ``[t_k, t_{k+1})``; an output declared ``depends_on`` an input reacts to that input *at the
same step*; every other output reacts only from the next step on (through the block's state), if
at all. Two identical blocks are fed the same input history except for one input at one step
``K``; which outputs differ at ``K`` and at ``K + 1`` then tells the timing exactly, and a block
that used the previous sample's inputs (a one-step lag) shows its reaction one step late.
"""

from __future__ import annotations

import numpy as np
import pytest

from hsvl1.baseline import BaselineController
from hsvl1.l1_blocks import L1FlightPath, L1Pitch, L1Velocity
from hsvl1.vehicle import Vehicle

H = 0.01
K = 6           # the perturbed step (after the latch at the first step)
N = K + 4       # steps run

_TRIM = Vehicle()
_TRIM.initialize([])
_X = _TRIM.outputs()
_Y = dict(zip(Vehicle.output_names(), _X, strict=True))
#: Inputs near the trimmed cruise, by name (every block's inputs are vehicle signals or commands).
BASE = {"V": _Y["V"], "gamma": _Y["gamma"], "theta": _Y["theta"], "q": _Y["q"], "h": _Y["h"],
        "alpha": _Y["alpha"], "Phi": _Y["Phi"], "V_ref": _Y["V"] + 5.0, "gamma_ref": 1e-3,
        "Phi_a": 0.01, "delta_e_a": -0.002, "q_c": 2e-3, "q_h": 0.0,
        "Phi_c": _TRIM.trim.Phi, "delta_e_c": _TRIM.trim.delta_e}
#: Size of the one-step perturbation of each input.
BUMP = {"V": 3.0, "h": 40.0, "V_ref": 3.0}

#: (block class, parameters, {output: inputs that must move it at the same step},
#:  {output: inputs whose bump it must react to at the next step}, inputs changed from BASE)
SAT = {"saturation_aware": 1.0}
#: Saturated commands (beyond Phi_max and de_max): the deficit and allocation paths are active.
CLIPPED = {"Phi_c": 1.5, "delta_e_c": 0.7}
CASES = {
    "baseline": (BaselineController, {}, {
        "Phi_c": ("V", "gamma", "theta", "q", "V_ref", "gamma_ref", "Phi_a"),
        "delta_e_c": ("V", "gamma", "theta", "q", "V_ref", "gamma_ref", "delta_e_a"),
        "Phi_b": ("V", "gamma", "theta", "q", "V_ref", "gamma_ref"),
        "delta_e_b": ("V", "gamma", "theta", "q", "V_ref", "gamma_ref")}, {}, None),
    "L1Velocity": (L1Velocity, {}, {"sigma_hat": ("V", "alpha")},
                   {"Phi_a": ("V", "V_ref", "alpha"), "V_hat": ("V", "alpha")}, None),
    "L1FlightPath": (L1FlightPath, {}, {"sigma_hat": ("gamma", "V", "alpha", "h", "Phi")},
                     {"theta_c": ("gamma", "gamma_ref", "V", "alpha", "h", "Phi"),
                      "q_c": ("gamma", "gamma_ref"), "gamma_hat": ("gamma", "V")}, None),
    "L1Pitch": (L1Pitch, {}, {"sigma_hat": ("q", "V", "h")},
                {"delta_e_a": ("q", "q_c", "V", "h"), "q_hat": ("q", "V")}, None),
    "L1Velocity-sat": (L1Velocity, SAT, {"sigma_hat": ("V", "alpha")},
                       {"Phi_a": ("V", "V_ref", "alpha")}, None),
    "L1Pitch-sat": (L1Pitch, SAT, {"sigma_hat": ("q", "V", "h")},
                    {"delta_e_a": ("q", "q_c", "V", "h")}, None),
    "L1FlightPath-sat": (L1FlightPath, SAT, {"sigma_hat": ("gamma", "V", "alpha", "h", "Phi")},
                         {"theta_c": ("gamma", "gamma_ref"), "q_c": ("gamma", "gamma_ref")},
                         None),
    "L1Velocity-sat-clipped": (L1Velocity, SAT, {
        "sigma_hat": ("V", "alpha", "Phi_c"),
        "Phi_a": ("V", "alpha", "h", "delta_e_c")},
        {"Phi_a": ("V", "V_ref", "alpha", "Phi_c")}, CLIPPED),
    "L1Pitch-sat-clipped": (L1Pitch, SAT, {
        "sigma_hat": ("q", "V", "h", "delta_e_c"), "q_h": ("delta_e_c",)},
        {"delta_e_a": ("q", "q_c", "V", "h", "delta_e_c")}, CLIPPED),
    "L1FlightPath-sat-hedged": (L1FlightPath, SAT, {
        "sigma_hat": ("gamma", "V", "alpha", "h", "Phi")},
        {"theta_c": ("gamma", "gamma_ref", "q_h"), "q_c": ("gamma", "gamma_ref", "q_h")},
        {"q_h": 2e-3}),
}


def _history(cls, base: dict[str, float] | None = None) -> list[list[float]]:
    """A slowly varying input history around ``base`` (default :data:`BASE`; the same for both
    twins)."""
    base = {**BASE, **(base or {})}
    names = cls.input_names()
    rng = np.random.default_rng(len(names))
    rows = []
    for k in range(N):
        row = []
        for n in names:
            scale = BUMP.get(n, 1e-3) * 0.1
            row.append(base[n] + scale * np.sin(0.7 * k + len(n)) + 0.01 * scale *
                       rng.standard_normal())
        rows.append(row)
    return rows


def _run(cls, params, history) -> list[list[float]]:
    blk = cls(params)
    blk.initialize(history[0])
    out = []
    for k, inputs in enumerate(history):
        blk.do_step(k * H, H, list(inputs))
        out.append(list(blk.outputs()))
    return out


def _moved(cls, params, name: str, base=None) -> tuple[set[str], set[str]]:
    """Outputs that differ at step K and at step K + 1 when input ``name`` is bumped at K."""
    history = _history(cls, base)
    bumped = [list(r) for r in history]
    bumped[K][cls.input_names().index(name)] += BUMP.get(name, 1e-3)
    a, b = _run(cls, params, history), _run(cls, params, bumped)
    outs = cls.output_names()
    assert a[:K] == b[:K]
    return ({o for o, x, y in zip(outs, a[K], b[K], strict=True) if x != y},
            {o for o, x, y in zip(outs, a[K + 1], b[K + 1], strict=True) if x != y})


@pytest.mark.parametrize("case", sorted(CASES))
def test_same_step_reaction_is_exactly_the_declared_feedthrough(case):
    """Bumping one input at step K moves, at K, every output required to react to it and no
    output whose ``depends_on`` does not name it."""
    cls, params, now, _, base = CASES[case]
    declared = {v.name: set(v.depends_on) for v in cls.OUTPUTS}
    for name in cls.input_names():
        at_k, _ = _moved(cls, params, name, base)
        must = {o for o, inputs in now.items() if name in inputs}
        assert must <= at_k, (case, name, "no same-step reaction", must - at_k)
        undeclared = {o for o in at_k if name not in declared[o]}
        assert not undeclared, (case, name, "undeclared feedthrough", undeclared)


@pytest.mark.parametrize("case", sorted(CASES))
def test_state_reaction_comes_at_the_next_step(case):
    """A bump at K reaches the states' outputs at K + 1 (not later); a static law (the baseline)
    has forgotten it at K + 1."""
    cls, params, _, nxt, base = CASES[case]
    for name in cls.input_names():
        _, at_k1 = _moved(cls, params, name, base)
        must = {o for o, inputs in nxt.items() if name in inputs}
        assert must <= at_k1, (case, name, "no reaction at the next step", must - at_k1)
        if cls is BaselineController:
            assert at_k1 == set(), (case, name, "a static law remembers a past input")


def test_baseline_each_step_is_the_law_of_that_steps_inputs():
    """Over a varying input sequence, every held command is eq. 11 of that step's inputs."""
    blk = BaselineController()
    ref = BaselineController()
    history = _history(BaselineController)
    blk.initialize(history[0])
    for k, inputs in enumerate(history):
        blk.do_step(k * H, H, inputs)
        ref.initialize(inputs)                      # the static law on these inputs alone
        assert blk.outputs() == ref.outputs(), k

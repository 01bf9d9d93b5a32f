"""Tests of the baseline pole placement and block (seed 3.1, docs/spec.md, section 3)."""

import numpy as np
import pytest

from hsvl1 import design
from hsvl1.baseline import BaselineController, design_baseline
from hsvl1.block import BlockInputError


def test_placed_poles_equal_the_chosen_ones():
    d = design_baseline()
    assert np.allclose(np.sort_complex(d.placed), np.sort_complex(np.array(design.BASELINE_POLES,
                                                                            dtype=complex)),
                       atol=1e-8)
    assert d.K.shape == (2, 4)


def test_full_loop_is_stable():
    d = design_baseline()
    assert d.full_closed.size == 12
    assert np.max(d.full_closed.real) < 0
    assert np.max(d.full_open.real) > 1.0          # short period unstable open loop


def test_block_parameters_start_from_design():
    d = design_baseline()
    blk = BaselineController()
    for i in range(2):
        for j in range(4):
            assert blk.parameters[f"K[{i + 1},{j + 1}]"] == d.K[i, j]
    assert blk.parameters["Phi_trim"] == d.trim.Phi
    assert blk.parameters["alpha_trim"] == d.trim.alpha


def test_law_equals_minus_K_chi_plus_trim_plus_augmentation():
    rng = np.random.default_rng(3)
    K = rng.normal(size=(2, 4))
    par = {f"K[{i + 1},{j + 1}]": K[i, j] for i in range(2) for j in range(4)}
    par.update(Phi_trim=0.3, delta_e_trim=0.2, alpha_trim=0.03)
    blk = BaselineController(par)
    V, g, th, q, Vr, gr, Pa, da = 7800.0, 0.004, 0.04, 0.002, 7790.0, 0.003, 0.01, -0.02
    blk.initialize([V, g, th, q, Vr, gr, Pa, da])
    blk.do_step(0.0, 0.01, [V, g, th, q, Vr, gr, Pa, da])
    chi = np.array([th - (gr + 0.03), q, g - gr, V - Vr])
    du = -K @ chi
    out = blk.outputs()
    assert out[2:] == pytest.approx(list(du), rel=1e-12)
    assert out[0] == pytest.approx(0.3 + du[0] + Pa, rel=1e-12)
    assert out[1] == pytest.approx(0.2 + du[1] + da, rel=1e-12)


def test_trim_inputs_give_trim_commands_and_refusal():
    d = design_baseline()
    x = d.trim.state
    blk = BaselineController()
    inp = [x[0], x[1], x[2], x[3], x[0], 0.0, 0.0, 0.0]
    blk.initialize(inp)
    assert blk.outputs()[0] == pytest.approx(d.trim.Phi, abs=1e-12)
    assert blk.outputs()[1] == pytest.approx(d.trim.delta_e, abs=1e-12)
    with pytest.raises(BlockInputError, match="Phi_a"):
        blk.do_step(0.0, 0.01, inp[:6] + [float("inf"), 0.0])
    assert BaselineController.MODEL_NAME == "BaselineController"

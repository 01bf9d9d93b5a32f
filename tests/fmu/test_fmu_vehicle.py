"""HypersonicVehicle FMU against its core block: same arithmetic, trim, scenario switches."""

from __future__ import annotations

import math

import pytest
from fmu_harness import base_inputs, input_sequence

MODEL = "HypersonicVehicle"
H = 0.01

DIAGNOSTICS = ("eps_CL_a", "eps_CL_de", "eps_CD_a", "eps_CM_a", "eps_ce", "eps_S", "eps_cbar",
               "eps_zT", "m_t", "Iyy_t", "d_Phi", "d_delta_e")

#: scenario switch -> (extra parameters, diagnostics that must change)
SCENARIOS = {
    "aero_uncertainty": ({}, {"eps_CL_a", "eps_CL_de", "eps_CD_a", "eps_CM_a", "eps_ce"}),
    "input_disturbance": ({}, {"d_Phi", "d_delta_e"}),
    "parametric_variation": ({}, {"eps_S", "eps_cbar", "eps_zT", "m_t", "Iyy_t"}),
    # fault times moved into the short test window; no diagnostic may move, the actuators must
    "reduced_control": ({"Phi_fault_time": 0.05, "delta_e_fault_time": 0.05}, set()),
}


def _vehicle_run(make_instance, name, parameters, inputs, n):
    inst = make_instance(MODEL, name)
    inst.initialize(parameters, dict(zip(inst.inputs, inputs[0], strict=True)))
    rows = [dict(zip(inst.outputs, inst.output_values(), strict=True))]
    for k in range(n):
        rows.append(dict(zip(inst.outputs, inst.step(k, inputs[k]), strict=True)))
    return rows


def test_fmu_equals_core_block(make_instance, extracted, trim_point):
    from hsvl1.vehicle import Vehicle

    base = base_inputs(MODEL, extracted[MODEL][1], trim_point)
    names = list(Vehicle.input_names())
    seq = input_sequence(base, names, 150)
    params = {"aero_uncertainty": True, "input_disturbance": True, "seed": 7}
    inst = make_instance(MODEL)
    inst.initialize(params, dict(zip(names, seq[0], strict=True)))
    core = Vehicle(params)
    core.initialize(seq[0])
    assert inst.output_values() == list(core.outputs())
    calc = [c.name for c in Vehicle.CALCULATED]
    assert inst.get(calc) == list(core.calculated())
    for k, row in enumerate(seq):
        fmu_out = inst.step(k, row)
        core.do_step(k * H, H, row)
        assert fmu_out == list(core.outputs()), f"step {k}"


def test_trimmed_vehicle_stays_put(make_instance, extracted, trim_point):
    inst = make_instance(MODEL)
    inst.initialize()
    phi, de = inst.get(["Phi_trim", "delta_e_trim"])
    v0, h0 = inst.get(["V", "h"])
    assert math.isclose(phi, trim_point["Phi_trim"])
    assert math.isclose(de, trim_point["delta_e_trim"])
    for k in range(100):
        inst.step(k, [phi, de])
    v1, gamma1, q1 = inst.get(["V", "gamma", "q"])
    assert abs(v1 - v0) < 1e-6
    assert abs(gamma1) < 1e-9 and abs(q1) < 1e-9


@pytest.mark.parametrize("switch", sorted(SCENARIOS))
def test_scenario_switch_changes_only_its_diagnostics(make_instance, extracted, trim_point,
                                                      switch):
    base = base_inputs(MODEL, extracted[MODEL][1], trim_point)
    names = ["Phi_c", "delta_e_c"]
    seq = [[base[n] for n in names]] * 20
    extra, expected = SCENARIOS[switch]
    nominal = _vehicle_run(make_instance, "nominal", {"seed": 3}, seq, len(seq))
    switched = _vehicle_run(make_instance, switch, {"seed": 3, switch: True, **extra}, seq,
                            len(seq))
    changed = {d for d in DIAGNOSTICS
               if any(a[d] != b[d] for a, b in zip(nominal, switched, strict=True))}
    assert changed == expected
    for d in set(DIAGNOSTICS) - expected:  # the others keep their nominal (neutral) values
        assert all(a[d] == b[d] for a, b in zip(nominal, switched, strict=True))
    if switch == "reduced_control":
        assert nominal[-1]["Phi"] != switched[-1]["Phi"]
        assert nominal[-1]["delta_e"] != switched[-1]["delta_e"]


def test_bare_fmpy_simulate_reaches_the_default_stop_time(built_fmus, tmp_path):
    """``fmpy simulate HypersonicVehicle.fmu`` with no option at all (fmpy then steps by 0.32 s
    over the 300-s default experiment): the vehicle integrates the long step with substeps of
    at most 0.005 s (hsvl1.vehicle.substeps_for) and the run reaches 300 s, exit 0."""
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path / "bare.csv"
    proc = subprocess.run([str(Path(sys.executable).with_name("fmpy")), "simulate",
                           str(built_fmus["HypersonicVehicle"]), "--output-file", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    last = out.read_text().strip().splitlines()[-1].split(",")
    assert float(last[0]) == pytest.approx(300.0)
    assert all(math.isfinite(float(x)) for x in last)

"""The kernels an FMU carries for the build machine's other CPython versions (build_fmus.py
``bundle_kernels``) are the Python reference bit for bit too.

Those interpreters need not have numpy (the blocks themselves then cannot run there), so the
kernels are exercised alone: the compiled modules are taken from the built FMUs, imported in a
process of the other interpreter and driven through the attributes they read, on plain stand-ins
for the blocks (``types.SimpleNamespace``); their outputs are compared with the reference's, run
here on the same input rows: the three L1 augmenters (``augmented-sat``'s velocity mode and the
saturation-aware pitch and flight-path modes), the baseline, the reference generator, the
transport delay and the vehicle's RK4 with constant coefficients. Skipped when the machine has
no other CPython >= 3.11.
"""

from __future__ import annotations

import inspect
import json
import random
import subprocess
import zipfile
from dataclasses import fields
from pathlib import Path

import pytest
from fmu_harness import build_fmus

from hsvl1 import kernels, model
from hsvl1.baseline import BaselineController
from hsvl1.delay import TransportDelay
from hsvl1.l1_blocks import L1FlightPath, L1Pitch, L1Velocity
from hsvl1.parameters import VehicleParameters
from hsvl1.reference import ReferenceGenerator
from hsvl1.trim import solve_trim

T = 0.01
NOM = VehicleParameters.nominal()
NOMINAL_NAMES = ("beta1", "beta2", "beta3", "beta4", "beta5", "beta6", "beta7", "beta8", "m", "S",
                 "cbar", "ce", "Iyy", "zT", "CL_a", "rho0", "h0", "hs")
L1_CASES = ((L1Velocity, {"saturation_aware": True, "hedge_reference": False,
                          "allocation_gain": 0.5, "allocation_onset": 0.81,
                          "preemptive_gain": 0.25}),
            (L1FlightPath, {"saturation_aware": True}),
            (L1Pitch, {"saturation_aware": True}),
            (L1Pitch, {"accumulator": False}))

# run in the folder of the compiled modules (``-c`` puts the working directory first on the path)
_DRIVER = r'''
import collections, json, sys
from types import SimpleNamespace as NS
case = json.load(open(sys.argv[1]))
import _l1_kernel, _baseline_kernel, _reference_kernel, _delay_kernel, _rk4_kernel
out = {"l1": [], "baseline": None, "reference": None, "delay": None, "rk4": None}
for c in case["l1"]:
    loop = NS(n=c["n"], use_accumulator=c["acc"], _fast=tuple(c["fast"]), x_hat=0.0, h_acc=0.0,
              sigma_hat=0.0, x_tilde=0.0, z=[0.0] * c["n"], u=0.0, u_rate=0.0)
    hedge = None if c["hedge_reference"] is None else NS(
        hedge_reference=c["hedge_reference"], x_h=0.0, Phi_prev=None)
    block = NS(loop=loop, hedge=hedge, INPUTS=(None,) * c["n_inputs"],
               OUTPUTS=(None,) * c["n_outputs"], T_s=c["T_s"],
               _h_tol=c["h_tol"], parameters=c["parameters"], y0=None, theta0=None,
               theta_h=0.0, allocation=0.0, k_next=0, _out=None)
    k = _l1_kernel.L1Kernel(block, c["channel"], NS(**c["nominal"]))
    rows = []
    for r in c["rows"]:
        assert k.step(0.01, r) is True
        rows.append(block._out)
    out["l1"].append(rows)
b = _baseline_kernel.BaselineKernel(tuple(case["baseline"]["law"]))
out["baseline"] = [b.step(0.01, r) for r in case["baseline"]["rows"]]
rc = case["reference"]
block = NS(_V0=rc["V0"], _gamma0=rc["gamma0"], _thresholds=tuple(rc["thresholds"]),
           _h_coef=0.01, _coef=tuple(rc["coef"]), xV=[0.0] * 3, xg=[0.0] * 3, _out=None)
k = _reference_kernel.ReferenceKernel(block, 0.01, 1e-9)
rows = []
for i in range(rc["steps"]):
    assert k.step(i * 0.01, 0.01) is True
    rows.append(block._out)
out["reference"] = rows
block = NS(n=3, _buffer=collections.deque([(0.25, 0.2)] * 3), _y=None)
k = _delay_kernel.DelayKernel(block, 0.01, 1e-9)
rows = []
for r in case["delay"]:
    assert k.step(0.01, r) is True
    rows.append(block._y)
out["delay"] = rows
namespace = {}
exec(case["rk4"]["scaled_terms"], namespace)
coef = NS(**case["rk4"]["coefficients"])
x = case["rk4"]["x"]
rows = []
for i, (Phi, de) in enumerate(case["rk4"]["inputs"]):
    x = _rk4_kernel.rk4_hold(x, Phi, de, coef, i * 0.01, 0.01, 2, None, namespace["_scaled_terms"])
    rows.append(x)
out["rk4"] = rows
print(json.dumps(out))
'''


def reference_blocks(factory):
    """A block built without its kernel (the Python reference)."""
    old = kernels.ENABLED
    kernels.ENABLED = False
    try:
        return factory()
    finally:
        kernels.ENABLED = old


def l1_rows(rng: random.Random, cls: type, n: int) -> list[list[float]]:
    rows = []
    for _ in range(n):
        V = 7702.0808 + rng.uniform(-300, 900)
        h = 85000.0 + rng.uniform(-2000, 2000)
        if cls is L1Velocity:
            rows.append([V, V + rng.uniform(-50, 50), 0.0287 + rng.uniform(-0.05, 0.05), h,
                         0.268, rng.uniform(-0.3, 1.5), rng.uniform(-0.7, 0.7)])
        elif cls is L1FlightPath:
            rows.append([rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), V,
                         0.0287 + rng.uniform(-0.05, 0.05), h, 0.268,
                         rng.uniform(-0.01, 0.01)])
        else:
            rows.append([rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), V, h,
                         rng.uniform(-0.7, 0.7)])
    return rows


def make_case() -> tuple[dict, dict]:
    """The input rows and constants for the driver, and the reference's outputs."""
    rng = random.Random(11)
    case: dict = {"l1": []}
    expected: dict = {"l1": []}
    for cls, mode in L1_CASES:
        block = reference_blocks(lambda c=cls, m=mode: c(m))
        rows = l1_rows(rng, cls, 400)
        block.initialize(rows[0])
        outs = []
        for k, r in enumerate(rows):
            block.do_step(k * T, T, list(r))
            outs.append(block.outputs())
        case["l1"].append({
            "n": block.loop.n, "acc": block.loop.use_accumulator, "fast": list(block.loop._fast),
            "hedge_reference": None if block.hedge is None else block.hedge.hedge_reference,
            "n_inputs": len(cls.INPUTS),
            "n_outputs": len(cls.OUTPUTS), "T_s": block.T_s, "h_tol": block._h_tol,
            "parameters": block.parameters, "channel": cls._CHANNEL,
            "nominal": {n: getattr(NOM, n) for n in NOMINAL_NAMES}, "rows": rows})
        expected["l1"].append(outs)
    base = reference_blocks(BaselineController)
    rows = [[7702.0808 + rng.uniform(-900, 900), rng.uniform(-0.05, 0.05),
             0.0287 + rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05),
             7702.0808 + rng.uniform(-900, 900), rng.uniform(-0.02, 0.02),
             rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)] for _ in range(400)]
    base.initialize(rows[0])
    expected["baseline"] = []
    for k, r in enumerate(rows):
        base.do_step(k * T, T, list(r))
        expected["baseline"].append(base.outputs())
    case["baseline"] = {"law": list(base._law), "rows": rows}
    ref = reference_blocks(lambda: ReferenceGenerator({"V_step_time": 0.5,
                                                       "gamma_step1_time": 0.5,
                                                       "gamma_step2_time": 1.5,
                                                       "gamma_step3_time": 2.5}))
    ref.initialize()
    expected["reference"] = []
    for k in range(400):
        ref.do_step(k * T, T)
        expected["reference"].append(ref.outputs())
    case["reference"] = {"V0": ref._V0, "gamma0": ref._gamma0,
                         "thresholds": list(ref._thresholds), "coef": list(ref._coef),
                         "steps": 400}
    delay = reference_blocks(lambda: TransportDelay({"delay": 0.03}))
    delay.initialize([0.25, 0.2])
    rows = [[rng.uniform(0, 1), rng.uniform(-0.5, 0.5)] for _ in range(100)]
    expected["delay"] = []
    for k, r in enumerate(rows):
        delay.do_step(k * T, T, list(r))
        expected["delay"].append(delay.outputs())
    case["delay"] = rows
    c = model.Coefficients(NOM)
    trim = solve_trim(7702.0808, 85000.0, 0.0, NOM)
    x = list(trim.state)
    inputs = [(trim.Phi + rng.uniform(-0.1, 0.1), trim.delta_e + rng.uniform(-0.05, 0.05))
              for _ in range(200)]
    expected["rk4"] = []
    for k, (Phi, de) in enumerate(inputs):
        x = model.rk4_hold_python(x, Phi, de, c, k * T, T, 2, None)
        expected["rk4"].append(x)
    case["rk4"] = {"scaled_terms": "from __future__ import annotations\n"
                                   + inspect.getsource(model._scaled_terms),
                   "coefficients": {f.name: getattr(c, f.name) for f in fields(VehicleParameters)},
                   "x": list(trim.state), "inputs": [list(p) for p in inputs]}
    return case, expected


def interpreter_ids() -> list[dict]:
    return build_fmus.interpreters()


@pytest.fixture(scope="module")
def case_and_expected():
    return make_case()


@pytest.mark.slow
@pytest.mark.parametrize("config", interpreter_ids() or [None],
                         ids=lambda c: "none" if c is None else f"cp{c['suffix'].split('-')[1]}")
def test_kernels_for_other_pythons_are_the_reference(built_fmus, case_and_expected, config,
                                                     tmp_path):
    if config is None:
        pytest.skip("no other CPython >= 3.11 on this machine")
    suffix = config["suffix"]
    modules = tmp_path / "modules"
    modules.mkdir()
    for model_name in ("L1Pitch", "BaselineController", "ReferenceGenerator", "TransportDelay",
                       "HypersonicVehicle"):
        with zipfile.ZipFile(built_fmus[model_name]) as z:
            for name in z.namelist():
                if name.endswith(suffix) and "/_" in name:
                    (modules / Path(name).name).write_bytes(z.read(name))
    case, expected = case_and_expected
    (tmp_path / "case.json").write_text(json.dumps(case))
    exe = Path(config["include"]).parents[1] / "bin" / f"python{config['version'][0]}." \
        f"{config['version'][1]}"
    proc = subprocess.run([str(exe), "-c", _DRIVER, str(tmp_path / "case.json")], cwd=modules,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout)
    # JSON carries floats exactly (repr); compare as text so -0.0 and 0.0 differ
    for key in ("l1", "baseline", "reference", "delay", "rk4"):
        assert json.dumps(got[key]) == json.dumps(expected[key]), key

"""Scenario V from the SSP's own parameter sets in libcosim, against the project's master.

``build/HypersonicL1.ssp`` carries every scenario and controller configuration of
``scenarios.toml`` as SSV parameter sets with one SSD variant per pair
(:mod:`cosim.study.parameter_sets`). libcosim (``libcosimpy``, from PyPI) runs the variants
``augmented_V.ssd`` and ``baseline_V.ssd`` of the unpacked archive as they are: no start value is
set by hand, the scenario's ``reduced_control = true`` comes from
``resources/parameters/scenario_V/HypersonicVehicle.ssv`` and the baseline variant leaves out the
three L1 components. The master plans the same runs from ``scenarios.toml`` itself
(:func:`cosim.study.api.plan`, Jacobi, the scheme libcosim uses); both in their own process
(:mod:`interop_engines`).

The augmented run goes to 210 s, past both faults of scenario V (engine 80 % at 120 s, elevator
50 % at 200 s), the baseline run to 130 s. Tolerance as in ``test_third_party_engines.py``:
``|difference| <= 1e-9 (range + 1)``, which admits libcosim's integer-nanosecond time (measured
about 5e-12 of the range); a scenario not applied (``reduced_control`` false) differs from it by
more than 1e-2 in ``Phi`` after 120 s, which the test checks on the master's scenario I.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from interop_common import HERE

#: (controller configuration, horizon [s])
CASES = {"augmented": 210.0, "baseline": 130.0}
FAULT = 120.0

pytestmark = pytest.mark.slow


def _start(engine: str, ssp: Path, scenario: str, controller: str, t_end: float,
           out: Path) -> subprocess.Popen:
    cmd = [sys.executable, str(HERE / "interop_engines.py"), engine, "--ssp", str(ssp),
           "--t-end", str(t_end), "--out", str(out), "--scenario", scenario,
           "--controller", controller]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def runs(built: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """``{(controller, engine): npz data or failure text}``, plus the master's scenario I
    (``("augmented", "master-I")``) for the negative control."""
    tmp = tmp_path_factory.mktemp("ssv")
    jobs = {}
    for ctrl, t_end in CASES.items():
        for engine in ("master", "libcosim"):
            out = tmp / f"{ctrl}_{engine}.npz"
            jobs[(ctrl, engine)] = (_start(engine, built, "V", ctrl, t_end, out), out)
    out = tmp / "I_master.npz"
    jobs[("augmented", "master-I")] = (_start("master", built, "I", "augmented", 130.0, out), out)
    results = {}
    for key, (proc, out) in jobs.items():
        stdout, stderr = proc.communicate(timeout=600)
        results[key] = (dict(np.load(out)) if proc.returncode == 0 and out.exists()
                        else f"exit {proc.returncode}\n{stdout[-2000:]}\n{stderr[-4000:]}")
    return results


def _get(runs: dict, key: tuple[str, str]) -> dict:
    data = runs[key]
    if isinstance(data, str):
        pytest.fail(f"{key} failed: {data}")
    return data


@pytest.mark.parametrize("controller", sorted(CASES))
def test_libcosim_runs_scenario_v_from_the_ssv_as_the_master_does(runs, controller):
    ref, lib = _get(runs, (controller, "master")), _get(runs, (controller, "libcosim"))
    n = int(round(CASES[controller] / 0.01))
    assert len(ref["time"]) == len(lib["time"]) == n
    assert set(ref) == set(lib)
    if controller == "baseline":
        assert not any(k.startswith("L1") for k in lib)  # the variant drops the L1 units
    for name, a in ref.items():
        tol = 1e-9 * (np.ptp(a) + 1.0)
        err = float(np.max(np.abs(lib[name] - a)))
        assert err <= tol, f"{name}: max |libcosim - master| = {err:.3g} > {tol:.3g}"


def test_the_parameter_set_is_what_makes_it_scenario_v(runs):
    """Scenario I (no parameter set) leaves the engine alone after 120 s; V's set does not."""
    v, i = _get(runs, ("augmented", "libcosim")), _get(runs, ("augmented", "master-I"))

    def window(data: dict, lo: float, hi: float) -> np.ndarray:
        t = data["time"]
        return data["HypersonicVehicle.Phi"][(t > lo) & (t <= hi)]

    before_v, before_i = window(v, 0.0, FAULT), window(i, 0.0, FAULT)
    assert np.allclose(before_v, before_i, rtol=0.0, atol=1e-9)   # the same run until 120 s
    after = np.abs(window(v, FAULT + 0.5, 130.0) - window(i, FAULT + 0.5, 130.0))
    assert after.max() > 1e-2

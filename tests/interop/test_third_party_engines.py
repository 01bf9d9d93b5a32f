"""Scenario I of the packed system in libcosim and in ``fmpy.ssp``, against the project's master.

Each engine runs ``build/HypersonicL1.ssp`` unchanged, in its own process
(:mod:`interop_engines`), for :data:`T_END` s, twice: scenario I as specified (the reference steps
come at 70 s and later, so the first 20 s are the trimmed cruise) and scenario I with the reference
schedule advanced by start values (:data:`EARLY_STEPS`: V and gamma steps at 1.005 s, gamma steps at
8.005 s and 14.005 s) so that the loops are actually exercised. The step times lie between grid
points, so time round-off (libcosim's integer nanoseconds, ``fmpy.ssp``'s ``time += step``) cannot
move a step by one sample. The comparison is against the project's master in **Jacobi** mode, the
scheme both third-party engines use. All arrays are aligned on the value after the step ending at
``t_k`` (see :mod:`interop_engines`).

libcosim (tolerance: ``|difference| <= 1e-9 * (range of the signal + 1)``, observed about 1e-13)
    Same scheme (every unit gets the outputs of the previous exchange), same initialization
    (libcosim propagates connected outputs to inputs in initialization mode, as the master's
    sweeps do), so the runs agree to round-off. The remaining difference is time: libcosim counts
    integer nanoseconds and hands the units ``t`` and ``h`` converted to double, which differ from
    the master's ``t_k = k * 0.01`` and ``h = 0.01`` in the last bits; the vehicle integrates with
    that ``h``, and the differences grow to ~1e-11 over 20 s.

fmpy.ssp (tolerances per signal in :data:`FMPY_TOL`: whole run and last 2 s)
    ``simulate_ssp`` sets every connector to 0.0 and propagates nothing during initialization
    (it applies only its ``parameter_set`` argument, not the SSD's parameter bindings, and has no
    connector start values). So on the first step (``t = 0``) every unit receives all-zero inputs:
    the vehicle flies ``[0, h)`` with ``Phi_c = delta_e_c = 0`` instead of the trim commands; the
    baseline and the L1 units refuse the measured ``V = 0`` and hold their initialized outputs for
    that one step (the adapter's start-up hold, ``hsvl1.fmi_adapter``: trim commands, zero
    augmentation), and the L1 units latch their operating point one step later. From the second
    step on the exchange is the same Jacobi exchange as the master's. The one-step kick is a
    transient the closed loop removes (measured, nominal variant: peaks 0.09 ft/s in V, 2.8e-5 rad
    in gamma, 0.08 ft in h; before the baseline held its first step too: 0.17 ft/s, 5e-5 rad): every
    difference must decay to under 5 % of its peak in the last 2 s, except the altitude, which no
    loop controls (an offset of a few hundredths of a foot stays), and the reference, which has no
    inputs and must agree exactly.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from interop_common import HERE

T_END = 20.0
EARLY_STEPS = {"ReferenceGenerator.V_step_time": 1.005,
               "ReferenceGenerator.gamma_step1_time": 1.005,
               "ReferenceGenerator.gamma_step2_time": 8.005,
               "ReferenceGenerator.gamma_step3_time": 14.005}
VARIANTS = {"nominal": {}, "early_steps": EARLY_STEPS}

#: signal -> (max |difference| over the run, max |difference| over the last 2 s), fmpy.ssp only
FMPY_TOL = {
    "HypersonicVehicle.V": (0.5, 0.01), "HypersonicVehicle.gamma": (2e-4, 5e-6),
    "HypersonicVehicle.theta": (2e-3, 5e-5), "HypersonicVehicle.q": (2e-2, 2e-4),
    "HypersonicVehicle.h": (0.5, 0.5), "HypersonicVehicle.alpha": (2e-3, 5e-5),
    "HypersonicVehicle.Phi": (0.2, 5e-3), "HypersonicVehicle.delta_e": (0.2, 1e-3),
    "ReferenceGenerator.V_ref": (1e-9, 1e-9), "ReferenceGenerator.gamma_ref": (1e-12, 1e-12),
    "BaselineController.Phi_c": (0.5, 5e-3), "BaselineController.delta_e_c": (0.3, 1e-3),
    "L1Velocity.Phi_a": (0.2, 5e-3), "L1FlightPath.q_c": (5e-3, 5e-5),
    "L1Pitch.delta_e_a": (0.1, 1e-3),
}
NOT_DECAYING = {"HypersonicVehicle.h", "ReferenceGenerator.V_ref", "ReferenceGenerator.gamma_ref"}


def _run(engine: str, ssp: Path, sets: dict[str, float], out: Path) -> subprocess.Popen:
    cmd = [sys.executable, str(HERE / "interop_engines.py"), engine, "--ssp", str(ssp),
           "--t-end", str(T_END), "--out", str(out)]
    for name, value in sets.items():
        cmd += ["--set", f"{name}={value!r}"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def runs(built: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """``{(variant, engine): npz data}`` for all engines and variants, run in parallel."""
    tmp = tmp_path_factory.mktemp("engines")
    procs = {}
    for variant, sets in VARIANTS.items():
        for engine in ("master", "libcosim", "fmpy-ssp"):
            out = tmp / f"{variant}_{engine}.npz"
            procs[(variant, engine)] = (_run(engine, built, sets, out), out)
    results: dict = {}
    for (variant, engine), (proc, out) in procs.items():
        stdout, stderr = proc.communicate(timeout=300)
        results[(variant, engine)] = (
            dict(np.load(out)) if proc.returncode == 0 and out.exists()
            else f"exit {proc.returncode}\n{stdout[-2000:]}\n{stderr[-4000:]}")
    return results


def _get(runs: dict, variant: str, engine: str) -> dict:
    data = runs[(variant, engine)]
    if isinstance(data, str):
        pytest.fail(f"{engine} ({variant}) failed: {data}")
    return data


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_libcosim_matches_master_jacobi(runs, variant):
    """libcosim equals the master (Jacobi) to round-off; see the module docstring."""
    ref, lib = _get(runs, variant, "master"), _get(runs, variant, "libcosim")
    assert len(lib["time"]) == len(ref["time"]) == int(round(T_END / 0.01))
    for name, a in ref.items():
        tol = 1e-9 * (np.ptp(a) + 1.0)
        err = np.max(np.abs(lib[name] - a))
        assert err <= tol, f"{name}: max |libcosim - master| = {err:.3g} > {tol:.3g}"


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_fmpy_ssp_matches_master_jacobi(runs, variant):
    """fmpy.ssp equals the master (Jacobi) up to its zero-start transient; see the module
    docstring."""
    ref, fp = _get(runs, variant, "master"), _get(runs, variant, "fmpy-ssp")
    assert len(fp["time"]) == len(ref["time"])
    late = fp["time"] > T_END - 2.0
    for name, (tol_all, tol_late) in FMPY_TOL.items():
        d = np.abs(fp[name] - ref[name])
        assert np.all(np.isfinite(fp[name])), name
        assert d.max() <= tol_all, f"{name}: max |fmpy.ssp - master| = {d.max():.3g} > {tol_all}"
        assert d[late].max() <= tol_late, (
            f"{name}: |fmpy.ssp - master| in the last 2 s = {d[late].max():.3g} > {tol_late}")
        if name not in NOT_DECAYING and d.max() > 0:
            assert d[late].max() <= 0.05 * d.max(), \
                f"{name}: the start-up difference does not decay"


def test_trimmed_cruise_is_kept_by_libcosim(runs):
    """Scenario I, first 20 s: the trimmed vehicle stays put in libcosim (as in the master)."""
    lib = _get(runs, "nominal", "libcosim")
    assert np.max(np.abs(lib["HypersonicVehicle.V"] - 7702.0808)) < 1e-6
    assert np.max(np.abs(lib["HypersonicVehicle.gamma"])) < 1e-9


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_fmpy_ssp_runs_the_unchanged_ssp(runs, variant):
    """``fmpy.ssp.simulate_ssp`` completes scenario I for 20 s with finite values everywhere."""
    fp = _get(runs, variant, "fmpy-ssp")
    assert len(fp["time"]) == int(round(T_END / 0.01))
    for name, a in fp.items():
        assert np.all(np.isfinite(a)), name
    assert np.max(np.abs(fp["HypersonicVehicle.V"] - fp["ReferenceGenerator.V_ref"])) < 2000.0

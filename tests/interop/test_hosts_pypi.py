"""The shipped system in two third-party hosts from PyPI, against the project's master (Jacobi).

Both hosts are installed into their own cached environments (:mod:`host_envs`, under
``build/host-envs/``; created on the first run, which needs PyPI) and run ``build/HypersonicL1.ssp``
as shipped, scenario I, for :data:`T_END` s. The reference is the project's master in Jacobi mode
(``interop_engines.py master``), aligned on the same convention (value after the step ending at
``t_k``).

fmu-manipulation-toolbox 2.0 (``fmucontainer``), exact
    ``fmucontainer -container HypersonicL1.ssp:0.01`` builds one FMU that embeds the six units and
    steps them in parallel (Jacobi). It initializes the units in SSD order and cuts the feedback
    loop before the first one; the SSD lists the vehicle first, which trims itself and needs no
    input, so every controller is initialized from the trimmed measurements, as in the project's
    master. The run equals the master to the last bit (tested to ``1e-9 (range + 1)``, as libcosim).
    A second container is built from the JSON description ``fmucontainer -dump-json`` writes for
    the same SSP, with start values that advance the reference steps (1.005, 8.005, 14.005 s) so
    that every loop is exercised; that description lists the units alphabetically, so there the
    baseline is initialized *before* the vehicle, from zero measurements: it then commands its trim
    (``hsvl1.baseline``), and the run is exact too.

cofmupy 1.0.0, start-up transient
    A plain configuration built from the SSD (its components and connections, ``cosim_method``
    Jacobi, and Gauss-Seidel for two ``PYTHONHASHSEED`` values, which set cofmupy's order inside the
    loop). cofmupy sets every input to 0, initializes, and runs the first step without passing any
    output to an input. So on the first step every controller receives ``V = 0`` and holds its
    initialized, trim-consistent outputs for that one step (``hsvl1.fmi_adapter``, start-up hold),
    and in Jacobi the vehicle flies ``[0, h)`` with ``Phi_c = delta_e_c = 0`` (no unit can give it
    its trim commands there: its inputs are the host's zeros). In Gauss-Seidel it depends on the
    order: a vehicle stepped after the baseline receives the held trim commands and starts exactly
    (differences at round-off), one stepped before it flies the first step with zero commands. The
    resulting transient decays: at most 0.09 ft/s in ``V`` and 2.8e-5 rad in ``gamma`` (measured),
    within the bound accepted for ``fmpy.ssp`` (:data:`TRANSIENT_BOUND`); every controlled signal
    decays to under 5 % of its peak difference in the last 2 s (the altitude, which no loop
    controls, keeps an offset of a few hundredths of a foot). The reference generator has no inputs
    and must agree exactly.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from host_envs import HostEnvError, ensure_env, host_environment
from interop_common import HERE

T_END = 20.0
H = 0.01
N = int(round(T_END / H))
EARLY_STEPS = {"V_step_time": 1.005, "gamma_step1_time": 1.005, "gamma_step2_time": 8.005,
               "gamma_step3_time": 14.005}
#: start-up transient accepted for hosts that propagate nothing (docs/hosts.md): max |difference|
TRANSIENT_BOUND = {"HypersonicVehicle.V": 0.2, "HypersonicVehicle.gamma": 5e-5}
NOT_DECAYING = {"HypersonicVehicle.h", "ReferenceGenerator.V_ref", "ReferenceGenerator.gamma_ref"}
_SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"


def _env_bin(name: str) -> Path:
    try:
        return ensure_env(name)
    except HostEnvError as exc:
        pytest.fail(f"host environment {name!r}: {exc}")


def _check(proc: subprocess.CompletedProcess, what: str) -> None:
    if proc.returncode != 0:
        pytest.fail(f"{what} failed (exit {proc.returncode}):\n{proc.stdout[-2000:]}\n"
                    f"{proc.stderr[-4000:]}")


def _master(ssp: Path, out: Path, sets: dict[str, float]) -> subprocess.Popen:
    cmd = [sys.executable, str(HERE / "interop_engines.py"), "master", "--ssp", str(ssp),
           "--t-end", str(T_END), "--out", str(out)]
    for name, value in sets.items():
        cmd += ["--set", f"ReferenceGenerator.{name}={value!r}"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait(proc: subprocess.Popen, out: Path, what: str) -> dict[str, np.ndarray]:
    stdout, stderr = proc.communicate(timeout=600)
    _check(subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), what)
    return dict(np.load(out))


def cofmupy_config(ssp: Path, unpack: Path, method: str) -> dict:
    """A plain cofmupy configuration from the SSD of ``ssp``: its components and connections."""
    with zipfile.ZipFile(ssp) as z:
        z.extractall(unpack)
    root = ET.parse(unpack / "SystemStructure.ssd").getroot()
    fmus = [{"id": c.get("name"), "path": str((unpack / c.get("source")).resolve())}
            for c in root.iter(f"{_SSD}Component")]
    targets: dict[tuple[str, str], list[dict[str, str]]] = {}
    for k in root.iter(f"{_SSD}Connection"):
        targets.setdefault((k.get("startElement"), k.get("startConnector")), []).append(
            {"id": k.get("endElement"), "variable": k.get("endConnector")})
    connections = [{"source": {"id": c, "variable": v}, "target": t}
                   for (c, v), t in targets.items()]
    return {"fmus": fmus, "connections": connections, "cosim_method": method}


@pytest.fixture(scope="module")
def runs(built: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    """Every run of this module: ``{label: {signal: array}}``."""
    tmp = tmp_path_factory.mktemp("hosts_pypi")
    masters = {"nominal": _master(built, tmp / "master.npz", {}),
               "early": _master(built, tmp / "master_early.npz", EARLY_STEPS)}
    out: dict[str, dict] = {}
    # fmu-manipulation-toolbox: build the containers, simulate them with this interpreter's fmpy
    tool = _env_bin("fmutool")
    work = tmp / "container"
    work.mkdir()
    shutil.copy(built, work / built.name)
    fmucontainer = [str(tool / "fmucontainer"), "-fmu-directory", str(work)]
    _check(subprocess.run(fmucontainer + ["-container", f"{built.name}:{H}", "-dump-json"],
                          cwd=work, capture_output=True, text=True, env=host_environment()),
           "fmucontainer (shipped SSP)")
    desc = json.loads((work / f"{built.stem}-dump.json").read_text())
    ref_fmu = next(f for f in desc["fmu"] if Path(f).stem == "ReferenceGenerator")
    desc["name"] = "early.fmu"
    desc["start"] = [[ref_fmu, name, repr(value)] for name, value in EARLY_STEPS.items()]
    (work / "early.json").write_text(json.dumps(desc, indent=1))
    _check(subprocess.run(fmucontainer + ["-container", "early.json"], cwd=work,
                          capture_output=True, text=True, env=host_environment()),
           "fmucontainer (JSON description with start values)")
    for label, fmu in (("container", work / f"{built.stem}.fmu"),
                       ("container_early", work / "early.fmu")):
        npz = tmp / f"{label}.npz"
        _check(subprocess.run([sys.executable, str(HERE / "host_fmucontainer.py"), str(fmu),
                               "--t-end", str(T_END), "--out", str(npz)],
                              capture_output=True, text=True), f"fmpy on {fmu.name}")
        out[label] = dict(np.load(npz))
    # cofmupy: plain configurations from the SSD
    cof = _env_bin("cofmupy")
    for label, method, seed in (("cofmupy", "jacobi", "0"), ("cofmupy_gs0", "gauss_seidel", "0"),
                                ("cofmupy_gs2", "gauss_seidel", "2")):
        config = tmp / f"{label}.json"
        config.write_text(json.dumps(cofmupy_config(built, tmp / f"{label}_ssp", method)))
        npz = tmp / f"{label}.npz"
        env = host_environment()
        env["PYTHONHASHSEED"] = seed
        _check(subprocess.run([str(cof / "python"), str(HERE / "host_cofmupy.py"), str(config),
                               "--t-end", str(T_END), "--out", str(npz)],
                              capture_output=True, text=True, env=env), f"cofmupy ({label})")
        out[label] = dict(np.load(npz))
    out["master"] = _wait(masters["nominal"], tmp / "master.npz", "master (Jacobi)")
    out["master_early"] = _wait(masters["early"], tmp / "master_early.npz",
                                "master (Jacobi, early steps)")
    return out


def _by_master_name(container: dict, master: dict) -> dict[str, np.ndarray]:
    """Container arrays (``<component in lower case>.<variable>``) under the master's names."""
    names = {(k.split(".", 1)[0].lower(), k.split(".", 1)[1]): k for k in master if k != "time"}
    out = {}
    for key, values in container.items():
        if key == "time":
            continue
        comp, var = key.split(".", 1)
        out[names[(comp, var)]] = values
    return out


@pytest.mark.parametrize("label, reference", [("container", "master"),
                                              ("container_early", "master_early")])
def test_fmucontainer_equals_the_master_jacobi(runs, label, reference):
    """fmucontainer from the shipped SSP (and from its JSON dump with advanced steps): exact."""
    ref = runs[reference]
    got = _by_master_name(runs[label], ref)
    assert len(runs[label]["time"]) == len(ref["time"]) == N
    expected = {"HypersonicVehicle." + v for v in ("V", "gamma", "theta", "q", "h", "alpha", "Phi")}
    expected |= {"ReferenceGenerator.V_ref", "ReferenceGenerator.gamma_ref",
                 "BaselineController.Phi_c", "BaselineController.delta_e_c", "L1Velocity.Phi_a",
                 "L1FlightPath.q_c", "L1Pitch.delta_e_a"}
    assert expected <= set(got)
    for name, a in got.items():
        tol = 1e-9 * (np.ptp(ref[name]) + 1.0)
        err = np.max(np.abs(a - ref[name]))
        assert err <= tol, f"{name}: max |fmucontainer - master| = {err:.3g} > {tol:.3g}"
    if label == "container_early":                     # the loops were exercised
        assert np.ptp(ref["HypersonicVehicle.V"]) > 100.0
        assert np.ptp(ref["L1Velocity.Phi_a"]) > 0.1


@pytest.mark.parametrize("label", ["cofmupy", "cofmupy_gs0", "cofmupy_gs2"])
def test_cofmupy_stays_within_the_start_up_transient(runs, label):
    """cofmupy from a plain configuration: runs through (no Discard at t = 0) and differs from the
    master only by the decaying transient of its all-zero first step."""
    ref, got = runs["master"], runs[label]
    assert len(got["time"]) == N
    for name in ref:
        if name == "time":
            continue
        assert name in got, name
        assert np.all(np.isfinite(got[name])), name
        d = np.abs(got[name] - ref[name])
        if name.startswith("ReferenceGenerator."):
            assert d.max() == 0.0, f"{name}: the reference differs by {d.max():.3g}"
        if name in TRANSIENT_BOUND:
            assert d.max() <= TRANSIENT_BOUND[name], (
                f"{name}: max |cofmupy - master| = {d.max():.3g} > {TRANSIENT_BOUND[name]}")
        if name not in NOT_DECAYING:                   # (round-off: an ordering that starts
            late = d[got["time"] > T_END - 2.0]        # the vehicle exactly, see docstring)
            floor = 1e-9 * (np.ptp(ref[name]) + 1.0)
            assert late.max() <= 0.05 * d.max() + floor, (
                f"{name}: the start-up difference does not decay")


def test_cofmupy_controllers_hold_their_trim_outputs_on_the_first_step(runs):
    """Row 0 (the step from t = 0, measured V = 0): baseline at its trim commands, no augmentation;
    from the second step on the controllers act on the vehicle's (perturbed) measurements."""
    got, ref = runs["cofmupy"], runs["master"]
    assert got["L1Velocity.Phi_a"][0] == got["L1Pitch.delta_e_a"][0] == 0.0
    assert got["L1FlightPath.q_c"][0] == 0.0
    assert got["BaselineController.Phi_c"][0] == pytest.approx(ref["BaselineController.Phi_c"][0],
                                                               rel=1e-12)
    assert got["BaselineController.delta_e_c"][0] == pytest.approx(
        ref["BaselineController.delta_e_c"][0], rel=1e-12)
    assert got["BaselineController.Phi_c"][1] != ref["BaselineController.Phi_c"][1]

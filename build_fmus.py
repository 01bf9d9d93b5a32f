#!/usr/bin/env python3
"""Build the six FMI 2.0 co-simulation FMUs and the SSP system of the project.

Usage::

    python build_fmus.py            # build what changed, validate everything, pack the SSP
    python build_fmus.py --force    # rebuild every FMU
    python build_fmus.py --only L1Pitch,L1Velocity

Steps
-----
1. For each unit of :data:`UNITS`, hash its sources (slave script, the whole ``components/hsvl1``
   package with its data, this file, the pythonfmu version). The unit is skipped only when
   ``build/fmu_stamps.json`` records that hash *and* the FMU passes :func:`stale_reason` (the archive
   exists, opens, passes its CRC checks, holds the expected members and has the SHA-256 recorded
   when it was built); a missing, truncated, corrupt or stale FMU is rebuilt, and the reason is
   printed. A build stages the core as ``hsvl1_<hash>`` and the slave script as
   ``<script>_<hash>.py`` (:func:`bundle_names`: per-build names, so that no two different FMUs,
   and no FMU and the host's installed ``hsvl1``, share a module in one process; the core imports
   itself relatively, which :func:`absolute_core_imports` enforces), then runs
   ``python -m pythonfmu build -f <script> -d <tmp> --handle-state --serialize-state
   [--no-variable-step] <staged package>`` in a subprocess (PythonFMU imports the slave module,
   and a module once imported keeps its code in a process) and moves the FMU to
   ``build/fmus/<ModelName>.fmu``.
2. The model description needs no rewriting: :meth:`hsvl1.fmi_adapter.BlockSlave.to_xml` already
   writes units, true output ``dependencies``, ``InitialUnknowns`` and the ``DefaultExperiment``.
   This script checks the archive's ``modelDescription.xml`` against the core Block declarations
   (names, causalities, value references, dependencies) and runs
   ``fmpy.validation.validate_fmu`` on every FMU; any problem makes it exit with status 1.
3. ``components/<ModelName>/README.md`` is regenerated from the Block declarations (variable
   tables) and the equation notes in :data:`UNITS`, so the documentation cannot drift.
4. ``build/HypersonicL1.ssp`` is written: ``SystemStructure.ssd`` (from the hand-written
   ``components/HypersonicL1.ssd``, validated against the SSP 1.0 schema and checked against the FMUs)
   plus ``resources/<ModelName>.fmu``.
"""

from __future__ import annotations

import argparse
import ast
import fnmatch
import hashlib
import importlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

ROOT = Path(__file__).resolve().parent
COMPONENTS = ROOT / "components"
CORE_DIR = COMPONENTS / "hsvl1"
BUILD_DIR = ROOT / "build"
FMU_DIR = BUILD_DIR / "fmus"
STAMP_FILE = BUILD_DIR / "fmu_stamps.json"
SSD_SOURCE = COMPONENTS / "HypersonicL1.ssd"
SSP_FILE = BUILD_DIR / "HypersonicL1.ssp"


@dataclass(frozen=True)
class Unit:
    """One FMU of the system.

    Attributes
    ----------
    model : str
        FMI model name (= slave class name = FMU file stem).
    script : str
        Slave script file name inside ``components/<model>/`` (unique module name).
    core : str
        ``"module:Class"`` of the core Block inside ``hsvl1``.
    variable_step : bool
        Whether the unit accepts communication steps other than its design step.
    summary : str
        One paragraph for the README.
    equations : tuple of str
        README bullet points naming the seed equations the unit implements.
    """

    model: str
    script: str
    core: str
    variable_step: bool
    summary: str
    equations: tuple[str, ...]

    @property
    def script_path(self) -> Path:
        """Absolute path of the slave script."""
        return COMPONENTS / self.model / self.script

    @property
    def fmu_path(self) -> Path:
        """Where the built FMU goes."""
        return FMU_DIR / f"{self.model}.fmu"

    def block_class(self) -> type:
        """Import and return the core Block class."""
        module, cls = self.core.split(":")
        return getattr(importlib.import_module(f"hsvl1.{module}"), cls)


UNITS: tuple[Unit, ...] = (
    Unit("HypersonicVehicle", "hsvl1_slave_hypersonic_vehicle.py", "vehicle:Vehicle", True,
         "The curve-fitted flexible air-breathing hypersonic vehicle (longitudinal), its engine and "
         "elevator actuators, and the scenario processes of SPEC section 4 (aerodynamic "
         "uncertainty, input disturbances, parametric variation, reduced control functionality). "
         "It trims itself at initialization (calculated parameters `*_trim`) and integrates with "
         "fixed-step RK4, `substeps` substeps per communication step. The RK4 runs in a compiled "
         "kernel (`resources/hsvl1_<hash>/_rk4_kernel.*.so`, built for CPython 3.11 on x86_64 "
         "Linux) when the importing Python can load it, and in pure Python otherwise; both give "
         "the same results bit for bit.",
         ("Rigid-body and flexible-mode equations of motion: seed eq. 1 (with `h_dot = V sin(gamma)`"
          ", SPEC 2; `q_dot`, `eta1_ddot`, `eta2_ddot` solved together, `k_i = 1 + psi_i^2/Iyy`).",
          "Forces, moment, thrust fit and modal forcing: seed eq. 2. Aerodynamic and thrust "
          "coefficients: seed eq. 3. Exponential atmosphere: seed eq. 4.",
          "Engine dynamics on `Phi`: seed eq. 5 (`zeta_e`, `omega_e`); elevator: first-order lag "
          "`tau_e` (SPEC 2); commands saturated before the actuators.",
          "Scenario II factors: seed eq. 26 / Table 2; scenario III disturbances: seed eq. 27; "
          "scenarios IV and V: SPEC section 4.")),
    Unit("BaselineController", "hsvl1_slave_baseline_controller.py",
         "baseline:BaselineController", True,
         "Pole-placement state feedback designed on the 4-state linearization at trim; sums trim, "
         "baseline increment and L1 augmentation into the actuator commands sent to the vehicle. "
         "Sampled: the commands computed from the inputs at `t_k` are held over the step.",
         ("Linearized model `chi_dot = A chi + B du + F`: seed eqs. 6-8 (Appendix).",
          "Gain matrix `K` (parameters `K[i,j]`): seed eqs. 9-10.",
          "Law `du_b = -K chi`: seed eq. 11, with `chi = [theta - (gamma_ref + alpha_trim), q, "
          "gamma - gamma_ref, V - V_ref]` (SPEC 3).",
          "Commands `Phi_c = Phi_trim + Phi_b + Phi_a`, `delta_e_c = delta_e_trim + delta_e_b + "
          "delta_e_a` (SPEC 3).")),
    Unit("L1Velocity", "hsvl1_slave_l1_velocity.py", "l1_blocks:L1Velocity", False,
         "Outer-loop L1 adaptive augmenter of the velocity channel; output `Phi_a` is added to the "
         "baseline's fuel-to-air ratio command. Sampled at `T_s` = 0.01 s, which must equal the "
         "communication step (any other step is refused with fmi2Discard).",
         ("Velocity dynamics `V_dot = R_V V + R_Phi Phi + f_V*`: seed eq. 15; input gain "
          "`b_V = R_Phi` (Appendix).",
          "State predictor: seed eq. 17; piecewise-constant adaptation law: seed eqs. 18-19.",
          "Control law and filter `D(s)`: seed eqs. 20-21.")),
    Unit("L1FlightPath", "hsvl1_slave_l1_flight_path.py", "l1_blocks:L1FlightPath", False,
         "Outer-loop L1 adaptive augmenter of the flight-path channel; outputs the virtual pitch "
         "command `theta_c` and its rate `q_c` (taken from the filter state), which `L1Pitch` "
         "tracks. Sampled at `T_s` = 0.01 s = communication step.",
         ("Flight-path dynamics: seed eqs. 14 and 16; input gain `b_gamma = -N_alpha` (Appendix).",
          "State predictor: seed eq. 17; adaptation law: seed eqs. 18-19.",
          "Control law `theta_c`, filter `D_gamma(s)` and `C_gamma(s)`: seed eqs. 20-21.")),
    Unit("L1Pitch", "hsvl1_slave_l1_pitch.py", "l1_blocks:L1Pitch", False,
         "Inner-loop L1 adaptive augmenter of the pitch-rate channel; output `delta_e_a` is added "
         "to the baseline's elevator command so that `q` follows `q_c`. Sampled at `T_s` = 0.01 s "
         "= communication step.",
         ("Pitch dynamics: seed eqs. 12-13; input gain `b_q = M_delta_e` (Appendix).",
          "State predictor, adaptation and control law with the structure of seed eqs. 17-21 "
          "(seed section 3.2.3).")),
    Unit("ReferenceGenerator", "hsvl1_slave_reference_generator.py",
         "reference:ReferenceGenerator", False,
         "Step schedule from the trimmed cruise (V_ref +800 ft/s at 70 s; gamma_ref +0.35 deg at "
         "70 s, -0.65 deg at 110 s, +0.3 deg at 160 s) through the command filters, discretized "
         "exactly. No inputs. Sampled at `T_s` = 0.01 s, which must equal the communication step: "
         "the output `r(t_k)` is held over the step, so a longer step would give a different "
         "signal; any other step is refused with fmi2Discard.",
         ("Velocity filter `F_V(s)`: seed eq. 22 with eq. 24.",
          "Flight-path filter `F_gamma(s)`: seed eq. 23 with eq. 25.",
          "Schedule: seed section 4.1 as read by SPEC section 5.")),
    # TEMPORARY (issue 12, branch wt/opencosim): converted to components/TransportDelay/unit.toml
    # by the coordinator at merge; summary and equations are those of that file.
    Unit("TransportDelay", "hsvl1_slave_transport_delay.py", "delay:TransportDelay", False,
         "Pure transport delay of the actuator commands `Phi_c` and `delta_e_c` by the parameter "
         "`delay` (a multiple of `T_s` = 0.01 s, default 0: pass-through). Inserted between the "
         "baseline controller and the vehicle by `components/HypersonicL1Delay.ssd`, it measures "
         "time-delay margins. Sampled at `T_s` = 0.01 s, which must equal the communication step "
         "(any other step is refused with fmi2Discard); before `t = delay` it holds the commands "
         "at `t_0` (the trim).",
         ("`y(t_k) = u(t_k - delay)`, `delay = n T_s`: a pure delay of `n` samples (SPEC section "
          "6, sample period); not in the seed paper.",)),
)

UNIT_BY_NAME = {u.model: u for u in UNITS}

GENERATED_NOTE = ("<!-- Generated by build_fmus.py from the core Block declarations and the notes in "
                  "its UNITS table; edit those, not this file. -->")


# -- hashing -------------------------------------------------------------------------------------
#: Files of ``components/hsvl1`` that do not go into an FMU: byte code, and the C file Cython
#: generates from ``_rk4_kernel.pyx`` (the FMU carries the source and the compiled module).
_NOT_BUNDLED = ("__pycache__", "*.pyc", "*.c")


def _bundled(path: Path) -> bool:
    rel = path.relative_to(CORE_DIR)
    return not any(part == "__pycache__" for part in rel.parts) and not any(
        fnmatch.fnmatch(path.name, pat) for pat in _NOT_BUNDLED)


def _iter_core_files() -> Iterable[Path]:
    for path in sorted(CORE_DIR.rglob("*")):
        if path.is_file() and _bundled(path):
            yield path


def source_hash(unit: Unit) -> str:
    """Hash of everything that goes into (or shapes) the unit's FMU.

    Parameters
    ----------
    unit : Unit
        The unit.

    Returns
    -------
    str
        Hex SHA-256 over the slave script, the ``hsvl1`` package files (path and content), this
        script and the pythonfmu version.
    """
    import pythonfmu

    h = hashlib.sha256()
    h.update(f"pythonfmu {pythonfmu.__version__}\n".encode())
    for path in (unit.script_path, Path(__file__).resolve(), *_iter_core_files()):
        h.update(str(path.relative_to(ROOT)).encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def _load_stamps() -> dict[str, dict[str, str]]:
    try:
        raw = json.loads(STAMP_FILE.read_text())
    except (OSError, ValueError):
        return {}
    # an entry of an older format (a bare source hash) is not a valid stamp: the unit is rebuilt
    return {k: v for k, v in raw.items() if isinstance(v, dict)} if isinstance(raw, dict) else {}


def _save_stamps(stamps: dict[str, dict[str, str]]) -> None:
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    tmp = STAMP_FILE.with_suffix(".tmp")
    tmp.write_text(json.dumps(stamps, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, STAMP_FILE)


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# -- isolation of the bundled code (issue 11 point 3) --------------------------------------------
def bundle_names(unit: Unit, digest: str) -> tuple[str, str]:
    """Per-build names of the bundled core package and of the slave module.

    PythonFMU runs every unit inside the host's interpreter, where modules are cached by name: a
    second FMU (or a second build of the same unit, or the host's installed ``hsvl1``) would
    otherwise share the first one's code. Both names carry the unit's source hash, so two FMUs
    share a module only when they were built from identical sources.

    Parameters
    ----------
    unit : Unit
        The unit.
    digest : str
        Its :func:`source_hash`.

    Returns
    -------
    tuple of str
        ``(package, module)``, e.g. ``("hsvl1_0123456789ab", "hsvl1_slave_l1_pitch_0123456789ab")``.
    """
    tag = digest[:12]
    return f"{CORE_DIR.name}_{tag}", f"{Path(unit.script).stem}_{tag}"


def absolute_core_imports(source: str, filename: str) -> list[str]:
    """``import hsvl1...`` / ``from hsvl1... import`` statements of a Python source (with line numbers).

    Inside an FMU the core must import itself relatively (``from .block import Block``), or it would
    reach the host's installed ``hsvl1`` (or another FMU's copy) instead of its own bundled copy.
    """
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        names = ([node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0
                 else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
        if any(n.split(".")[0] == CORE_DIR.name for n in names):
            found.append(f"{filename}:{node.lineno}")
    return found


def stage_sources(unit: Unit, digest: str, stage: Path) -> tuple[Path, Path]:
    """Write the slave script and the core package under their per-build names into ``stage``.

    The script's ``from hsvl1... import`` lines are pointed at the per-build package; the core is
    copied unchanged (its imports are relative).

    Returns
    -------
    tuple of Path
        ``(script, package directory)``.

    Raises
    ------
    RuntimeError
        When the bundled core imports ``hsvl1`` absolutely (it would not be isolated).
    """
    package, module = bundle_names(unit, digest)
    pkg_dir = stage / package
    shutil.copytree(CORE_DIR, pkg_dir, ignore=shutil.ignore_patterns(*_NOT_BUNDLED))
    leaks = [hit for f in sorted(pkg_dir.rglob("*.py"))
             for hit in absolute_core_imports(f.read_text(), f"{CORE_DIR.name}/"
                                              f"{f.relative_to(pkg_dir)}")]
    if leaks:
        raise RuntimeError(f"{unit.model}: the core imports {CORE_DIR.name} absolutely at "
                           f"{', '.join(leaks)}; use relative imports inside the package")
    text = unit.script_path.read_text()
    lines = text.splitlines(keepends=True)
    for hit in absolute_core_imports(text, unit.script):
        i = int(hit.rsplit(":", 1)[1]) - 1
        lines[i] = lines[i].replace(f"from {CORE_DIR.name}", f"from {package}", 1)
    script = stage / f"{module}.py"
    script.write_text("".join(lines))
    left = absolute_core_imports(script.read_text(), unit.script)
    if left:
        raise RuntimeError(f"{unit.model}: cannot point {', '.join(left)} at {package} (write the "
                           f"slave script's core imports as 'from {CORE_DIR.name}... import ...')")
    return script, pkg_dir


# -- building ------------------------------------------------------------------------------------
def build_unit(unit: Unit, digest: str) -> None:
    """Run ``pythonfmu build`` for one unit in a subprocess and move the FMU into place.

    Parameters
    ----------
    unit : Unit
        The unit.
    digest : str
        Its :func:`source_hash` (names the bundled package and module, see :func:`bundle_names`).

    Raises
    ------
    RuntimeError
        When the build fails (its output is included).
    """
    FMU_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"fmu_{unit.model}_", dir=BUILD_DIR) as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        script, pkg_dir = stage_sources(unit, digest, stage)
        cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(script),
               "-d", tmp, "--handle-state", "--serialize-state"]
        if not unit.variable_step:
            cmd.append("--no-variable-step")
        cmd.append(str(pkg_dir))
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            [str(stage)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        built = Path(tmp) / f"{unit.model}.fmu"
        if proc.returncode != 0 or not built.exists():
            raise RuntimeError(f"pythonfmu build of {unit.model} failed (exit {proc.returncode}):\n"
                               f"{proc.stdout}\n{proc.stderr}")
        annotate_timing(built, unit.model)
        os.replace(built, unit.fmu_path)


def annotate_timing(fmu: Path, model: str) -> None:
    """Write ``<VendorAnnotations><Tool name="hypersonic-l1-cosim"><Unit timing=".."/>`` (the
    ``timing`` of ``components/<model>/unit.toml``, default sampled) into the FMU's model
    description, before ``ModelVariables`` as the FMI 2.0 schema orders it (issue 12)."""
    decl = COMPONENTS / model / "unit.toml"
    timing = tomllib.loads(decl.read_text()).get("timing", "sampled") if decl.exists() else "sampled"
    tmp = fmu.with_suffix(".annotated")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode("utf-8")
                tag = (f'<VendorAnnotations><Tool name="hypersonic-l1-cosim"><Unit timing='
                       f'"{timing}"/></Tool></VendorAnnotations>\n  ')
                text = text.replace("<ModelVariables>", tag + "<ModelVariables>", 1)
                data = text.encode("utf-8")
            dst.writestr(info, data)
    os.replace(tmp, fmu)


def stale_reason(unit: Unit, digest: str, stamp: object) -> str | None:
    """Why the built FMU of ``unit`` cannot be reused, or ``None`` when it can (issue 10 point 5).

    The FMU is reused only when it exists, its stamp records the current source hash, the archive
    opens and its members pass their CRC check, it holds the per-build slave module and package
    (:func:`bundle_names`), and its SHA-256 equals the one recorded when it was built.

    Parameters
    ----------
    unit : Unit
        The unit.
    digest : str
        Its current :func:`source_hash`.
    stamp : object
        Its entry of ``build/fmu_stamps.json`` (``None`` when absent).

    Returns
    -------
    str or None
        A short reason (``"missing"``, ``"sources changed"``, ``"corrupt archive: ..."``, ...).
    """
    path = unit.fmu_path
    if not path.is_file():
        return "missing"
    if not isinstance(stamp, dict) or stamp.get("source") != digest:
        return "sources changed" if isinstance(stamp, dict) else "no build stamp"
    package, module = bundle_names(unit, digest)
    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
            names = set(z.namelist())
            slave = z.read("resources/slavemodule.txt").decode() \
                if "resources/slavemodule.txt" in names else ""
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        return f"corrupt archive: {exc}"
    if bad is not None:
        return f"corrupt archive: member {bad} fails its CRC check"
    wanted = ("modelDescription.xml", f"binaries/linux64/{unit.model}.so",
              f"resources/{module}.py", f"resources/{package}/__init__.py")
    missing = [n for n in wanted if n not in names]
    if missing:
        return f"incomplete archive: no {', '.join(missing)}"
    if (slave.split() or [""])[0] != module:
        return f"slave module is {(slave.split() or ['missing'])[0]}, expected {module}"
    if file_sha256(path) != stamp.get("fmu_sha256"):
        return "archive differs from the one built"
    return None


# -- checking ------------------------------------------------------------------------------------
def read_model_description_xml(fmu: Path) -> ET.Element:
    """Parse ``modelDescription.xml`` of an FMU archive."""
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def check_model_description(unit: Unit, root: ET.Element) -> list[str]:
    """Compare the archive's model description with the core Block declarations.

    Returns
    -------
    list of str
        Problems found (empty when consistent).
    """
    problems: list[str] = []
    block = unit.block_class()
    expected = ([(v, "input") for v in block.INPUTS] + [(v, "output") for v in block.OUTPUTS]
                + [(v, "parameter") for v in block.PARAMETERS]
                + [(v, "calculatedParameter") for v in block.CALCULATED])
    svs = root.findall("ModelVariables/ScalarVariable")
    if root.get("modelName") != unit.model:
        problems.append(f"{unit.model}: modelName is {root.get('modelName')!r}")
    if getattr(block, "MODEL_NAME", unit.model) != unit.model:
        problems.append(f"{unit.model}: core block MODEL_NAME is {block.MODEL_NAME!r}")
    if len(svs) != len(expected):
        problems.append(f"{unit.model}: {len(svs)} variables in the model description, "
                        f"{len(expected)} declared by the core block")
        return problems
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    for i, (sv, (var, causality)) in enumerate(zip(svs, expected)):
        if sv.get("name") != var.name or sv.get("causality") != causality:
            problems.append(f"{unit.model}: variable {i + 1} is {sv.get('name')}/"
                            f"{sv.get('causality')}, declared {var.name}/{causality}")
        if sv.get("valueReference") != str(i):
            problems.append(f"{unit.model}: {var.name} has valueReference "
                            f"{sv.get('valueReference')}, expected {i}")
        problems.extend(_check_bounds(unit.model, sv, var))
    outputs = {u.get("index"): u.get("dependencies")
               for u in root.findall("ModelStructure/Outputs/Unknown")}
    for var in block.OUTPUTS:
        want = " ".join(str(index[n]) for n in sorted(var.depends_on or (), key=index.get))
        got = outputs.get(str(index[var.name]))
        if got != want:
            problems.append(f"{unit.model}: output {var.name} dependencies {got!r}, "
                            f"expected {want!r}")
    exp = root.find("DefaultExperiment")
    if exp is None or exp.get("stopTime") != "300.0" or exp.get("stepSize") != "0.01":
        problems.append(f"{unit.model}: DefaultExperiment missing or not 0..300 s step 0.01 s")
    cs = root.find("CoSimulation")
    if cs is None or cs.get("canGetAndSetFMUstate") != "true" \
            or cs.get("canSerializeFMUstate") != "true":
        problems.append(f"{unit.model}: FMU state capabilities not declared")
    return problems


def _check_bounds(model: str, sv: ET.Element, var: Any) -> list[str]:
    """``min``/``max`` of one ScalarVariable against the Block declaration (``Variable.min/max``).

    Only Real and Integer may carry bounds; each must equal the declared bound exactly.
    """
    problems: list[str] = []
    typ = next(iter(sv), None)
    if typ is None:
        return [f"{model}: {var.name} has no type element"]
    for attr in ("min", "max"):
        declared = getattr(var, attr, None)
        raw = typ.get(attr)
        if declared is None:
            if raw is not None:
                problems.append(f"{model}: {var.name} has {attr}={raw!r}, none declared")
            continue
        if typ.tag not in ("Real", "Integer"):
            problems.append(f"{model}: {var.name} is {typ.tag}, cannot carry {attr}")
            continue
        try:
            ok = raw is not None and (float(raw) == float(declared) if typ.tag == "Real"
                                      else int(raw) == int(declared))
        except ValueError:
            ok = False
        if not ok:
            problems.append(f"{model}: {var.name} {attr}={raw!r}, declared {declared!r}")
    return problems


def validate(fmu: Path) -> list[str]:
    """``fmpy.validation.validate_fmu`` problems of one FMU."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(fmu)))


def fmu_variables(fmu: Path) -> dict[str, str]:
    """Variable name -> causality of an FMU."""
    root = read_model_description_xml(fmu)
    return {sv.get("name"): sv.get("causality")
            for sv in root.findall("ModelVariables/ScalarVariable")}


_SSD_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
           "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}


def check_ssd(ssd: Path, fmus: dict[str, Path]) -> list[str]:
    """Check the SSD against the SSP 1.0 schema and the FMUs it references.

    Every component's ``source`` must be ``resources/<name>.fmu`` of a known FMU; every connector
    must be a variable of that FMU with the same causality (``input``/``output``/``parameter``/
    ``calculatedParameter``); every connection must run from an output (or calculated parameter)
    connector to an input (or parameter) connector; no input may be driven twice.

    Parameters
    ----------
    ssd : Path
        The ``SystemStructure.ssd`` to check.
    fmus : dict
        Model name -> FMU path.

    Returns
    -------
    list of str
        Problems found.
    """
    from fmpy.ssp.ssd import validate_tree
    from lxml import etree

    problems: list[str] = []
    try:
        validate_tree(etree.parse(str(ssd)).getroot(), "SystemStructureDescription.xsd")
    except Exception as exc:  # fmpy raises a plain Exception with the schema errors
        problems.append(f"{ssd.name}: {exc}")
    root = ET.parse(ssd).getroot()
    system = root.find("ssd:System", _SSD_NS)
    if system is None:
        return problems + [f"{ssd.name}: no ssd:System"]
    if system.find("ssd:Connectors", _SSD_NS) is not None:
        problems.append(f"{ssd.name}: system-level connectors present (libcosim refuses them)")
    if root.find("ssd:DefaultExperiment", _SSD_NS) is None:
        problems.append(f"{ssd.name}: no ssd:DefaultExperiment")
    kinds: dict[tuple[str, str], str] = {}
    for comp in system.findall("ssd:Elements/ssd:Component", _SSD_NS):
        name = comp.get("name")
        source = comp.get("source", "")
        model = Path(source).stem
        if source != f"resources/{model}.fmu" or model not in fmus:
            problems.append(f"{ssd.name}: component {name} has source {source!r}, not an FMU "
                            "of the project")
            continue
        variables = fmu_variables(fmus[model])
        for conn in comp.findall("ssd:Connectors/ssd:Connector", _SSD_NS):
            cname, kind = conn.get("name"), conn.get("kind")
            if cname not in variables:
                problems.append(f"{ssd.name}: {name}.{cname} is not a variable of {model}.fmu")
            elif variables[cname] != kind:
                problems.append(f"{ssd.name}: {name}.{cname} has kind {kind!r} but causality "
                                f"{variables[cname]!r} in {model}.fmu")
            kinds[(name, cname)] = kind
    driven: set[tuple[str, str]] = set()
    for con in system.findall("ssd:Connections/ssd:Connection", _SSD_NS):
        start = (con.get("startElement"), con.get("startConnector"))
        end = (con.get("endElement"), con.get("endConnector"))
        sk, ek = kinds.get(start), kinds.get(end)
        if sk not in ("output", "calculatedParameter"):
            problems.append(f"{ssd.name}: connection start {start[0]}.{start[1]} is "
                            f"{sk or 'not a declared connector'}, not an output")
        if ek not in ("input", "parameter"):
            problems.append(f"{ssd.name}: connection end {end[0]}.{end[1]} is "
                            f"{ek or 'not a declared connector'}, not an input")
        if end in driven:
            problems.append(f"{ssd.name}: {end[0]}.{end[1]} is driven by more than one connection")
        driven.add(end)
    return problems


def write_ssp(fmus: dict[str, Path], ssd: Path = SSD_SOURCE, ssp: Path = SSP_FILE) -> None:
    """Write ``ssp`` (``ssd`` as SystemStructure.ssd plus the FMUs it uses) atomically."""
    used = {Path(c.get("source", "")).stem for c in ET.parse(ssd).getroot().iterfind(
        "ssd:System/ssd:Elements/ssd:Component", _SSD_NS)}
    tmp = ssp.with_suffix(".ssp.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(ssd, "SystemStructure.ssd")
        for model, path in sorted(fmus.items()):
            if model in used:
                z.write(path, f"resources/{model}.fmu", compress_type=zipfile.ZIP_STORED)
    os.replace(tmp, ssp)


# -- README generation ---------------------------------------------------------------------------
def _fmt(var, role: str) -> str:
    if var.kind == "boolean":
        return "true" if var.start else "false"
    if var.kind == "integer":
        return str(int(var.start))
    return f"{float(var.start):.10g}"


def _table(rows: Sequence, role: str, block) -> list[str]:
    if not rows:
        return ["(none)", ""]
    if role == "output":
        head = ["| name | unit | type | depends directly on | description |",
                "|---|---|---|---|---|"]
    elif role == "calculated":
        head = ["| name | unit | type | description |", "|---|---|---|---|"]
    else:
        head = ["| name | unit | type | start | description |", "|---|---|---|---|---|"]
    lines = list(head)
    for v in rows:
        desc = v.description.replace("|", "\\|")
        unit = v.unit.replace("|", "\\|")
        if role == "output":
            deps = ", ".join(f"`{d}`" for d in v.depends_on) if v.depends_on else "state only"
            lines.append(f"| `{v.name}` | {unit} | {v.kind} | {deps} | {desc} |")
        elif role == "calculated":
            lines.append(f"| `{v.name}` | {unit} | {v.kind} | {desc} |")
        else:
            lines.append(f"| `{v.name}` | {unit} | {v.kind} | {_fmt(v, role)} | {desc} |")
    return lines + [""]


def readme_text(unit: Unit) -> str:
    """The complete ``README.md`` of a unit, generated from its Block declarations."""
    block = unit.block_class()
    lines = [f"# {unit.model}", "", GENERATED_NOTE, "",
             f"FMI 2.0 co-simulation unit `build/fmus/{unit.model}.fmu`, built with PythonFMU from "
             f"`{unit.script}` around the core block `hsvl1.{unit.core.replace(':', '.')}` "
             "(generic adapter: `hsvl1.fmi_adapter.BlockSlave`).", "",
             unit.summary, "", "## Equations (numbers of the seed paper)", ""]
    lines += [f"- {e}" for e in unit.equations]
    lines += ["", "## FMI behaviour", "",
              "- Outputs are `initial=\"calculated\"`: valid after `fmi2ExitInitializationMode` (and "
              "computed on demand when read during initialization mode).",
              "- Parameters are `variability=\"fixed\"`: the core block is built from them when "
              "initialization ends; a refused value makes `fmi2ExitInitializationMode` fail "
              "(PythonFMU reports fmi2Fatal) after an fmi2Error log message naming the parameter.",
              "- A non-finite input or a refused step size makes `fmi2DoStep` return fmi2Discard "
              "with an error message naming the input; the state is unchanged.",
              "- `canGetAndSetFMUstate` and `canSerializeFMUstate` are true; the state includes the "
              "core block's internal state (bit-identical resumption).",
              f"- `canHandleVariableCommunicationStepSize` is "
              f"{'true' if unit.variable_step else 'false (the step must equal `T_s`)'}.",
              "- Default experiment: 0 to 300 s, step 0.01 s.", "",
              "## Inputs", ""]
    lines += _table(block.INPUTS, "input", block)
    lines += ["## Outputs", "",
              "\"Depends directly on\" is the FMI `dependencies` of `ModelStructure/Outputs`.", ""]
    lines += _table(block.OUTPUTS, "output", block)
    lines += ["## Parameters", ""]
    lines += _table(block.PARAMETERS, "parameter", block)
    lines += ["## Calculated parameters", ""]
    lines += _table(block.CALCULATED, "calculated", block)
    return "\n".join(lines).rstrip() + "\n"


def update_readme(unit: Unit) -> bool:
    """Rewrite ``components/<model>/README.md`` if its content changed; return whether it did."""
    path = COMPONENTS / unit.model / "README.md"
    text = readme_text(unit)
    if path.exists() and path.read_text() == text:
        return False
    path.write_text(text)
    return True


# -- main ----------------------------------------------------------------------------------------
DESIGN_REPORT = ROOT / "results" / "design.md"


def update_design_report() -> bool:
    """Write ``results/design.md`` from :mod:`hsvl1.design` (issue 3: the build writes it); only
    touches the file when its content changes. Returns whether it was written."""
    import tempfile

    from hsvl1.design import write_design_report

    DESIGN_REPORT.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp) / "design.md"
        write_design_report(fresh)
        text = fresh.read_text()
    if DESIGN_REPORT.exists() and DESIGN_REPORT.read_text() == text:
        return False
    DESIGN_REPORT.write_text(text)
    return True


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--force", action="store_true", help="rebuild every FMU")
    parser.add_argument("--only", default="",
                        help="comma-separated model names to consider (default: all six)")
    parser.add_argument("--no-ssp", action="store_true", help="do not write the SSP archive")
    args = parser.parse_args(argv)
    names = [n for n in args.only.split(",") if n] or [u.model for u in UNITS]
    unknown = [n for n in names if n not in UNIT_BY_NAME]
    if unknown:
        print(f"build_fmus: unknown model name(s) {', '.join(unknown)}", file=sys.stderr)
        return 2
    units = [UNIT_BY_NAME[n] for n in names]
    stamps = _load_stamps()
    problems: list[str] = []
    for unit in units:
        digest = source_hash(unit)
        reason = "--force" if args.force else stale_reason(unit, digest, stamps.get(unit.model))
        if reason is None:
            print(f"skipped  {unit.model:<20} (up to date, archive verified)")
        else:
            t0 = time.perf_counter()
            try:
                build_unit(unit, digest)
            except RuntimeError as exc:
                print(str(exc), file=sys.stderr)
                stamps.pop(unit.model, None)
                _save_stamps(stamps)
                return 1
            package, module = bundle_names(unit, digest)
            stamps[unit.model] = {"source": digest, "fmu_sha256": file_sha256(unit.fmu_path),
                                  "package": package, "module": module}
            _save_stamps(stamps)
            print(f"built    {unit.model:<20} -> {unit.fmu_path.relative_to(ROOT)} "
                  f"({reason}; {time.perf_counter() - t0:.1f} s)")
        found = check_model_description(unit, read_model_description_xml(unit.fmu_path))
        found += [f"{unit.model}: {p}" for p in validate(unit.fmu_path)]
        print(f"{'valid   ' if not found else 'INVALID '} {unit.model:<20} "
              f"({len(found)} problem{'s' if len(found) != 1 else ''})")
        problems += found
        if update_readme(unit):
            print(f"updated  components/{unit.model}/README.md")
    if not args.no_ssp and len(units) == len(UNITS):
        fmus = {u.model: u.fmu_path for u in UNITS}
        for ssd in sorted(COMPONENTS.glob("*.ssd")):  # every components/<stem>.ssd -> build/<stem>.ssp
            ssp = BUILD_DIR / f"{ssd.stem}.ssp"
            ssd_problems = check_ssd(ssd, fmus)
            problems += ssd_problems
            if not ssd_problems:
                write_ssp(fmus, ssd, ssp)
                print(f"packed   {ssp.relative_to(ROOT)}")
    if len(units) == len(UNITS) and update_design_report():
        print(f"updated  {DESIGN_REPORT.relative_to(ROOT)}")
    for p in problems:
        print(f"problem: {p}", file=sys.stderr)
    if problems:
        print(f"build_fmus: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Build, validate and pack the FMUs of the component set and its SSP systems.

Usage::

    python build_fmus.py            # build what changed, validate everything, pack the SSPs
    python build_fmus.py --force    # rebuild every FMU
    python build_fmus.py --only L1Pitch,L1Velocity

The units are discovered, not listed: every folder ``components/<Model>/`` with a ``unit.toml``
(:func:`unitdecl.discover_units`; the format is in :mod:`unitdecl.declaration`).

Steps
-----
1. **Build.** For each unit, :func:`unitdecl.fmu_stage.source_hash` hashes what goes into its FMU
   (the FMU-relevant part of ``unit.toml``, the slave script, the whole ``components/hsvl1`` core
   with its data, :mod:`unitdecl.fmu_stage` and the pythonfmu version; *not* the README prose). The
   unit is skipped only when ``build/fmu_stamps.json`` records that hash *and* the FMU passes
   :func:`stale_reason`; otherwise it is rebuilt and the reason printed. A build stages the core and
   the slave script under per-build names (:func:`unitdecl.fmu_stage.stage_sources`), runs
   ``python -m pythonfmu build`` in a subprocess (PythonFMU imports the slave module, and a module
   once imported keeps its code in a process), adds the unit's declared timing to the model
   description (:func:`unitdecl.fmu_stage.annotate_fmu`) and moves the FMU to
   ``build/fmus/<Model>.fmu``. The staged core keeps only the compiled kernels the unit's block
   runs (its ``KERNELS``, hsvl1/kernels.py), each for every CPython of this machine from 3.11 on
   (:func:`bundle_kernels`: the in-place build's module for this interpreter, the others compiled
   from the same generated C with each interpreter's headers and the same flags, cached in
   ``build/kernels/``), with their debug information stripped; on another Python the unit runs
   its Python reference and says so once (a warning through the FMI logger).
2. **Validate.** The archive's ``modelDescription.xml`` is checked against the core Block
   declarations and ``unit.toml`` (:func:`unitdecl.checks.check_model_description`) and by
   ``fmpy.validation.validate_fmu``; any problem makes the script exit with status 1. The unit's
   ``README.md`` is regenerated from the same declarations (:mod:`unitdecl.readme`; written only
   when its text changes), and so are the FMU's ``documentation/index.html`` and its model
   description's ``description`` (:func:`unitdecl.documentation.stage_documentation`: the archive
   is rewritten only when they changed, without a rebuild, and its stamp follows).
3. **Pack.** Every ``components/<System>.ssd`` is checked against the SSP 1.0 schema and the FMUs
   (:func:`check_ssd`, reading the SSD with :func:`cosim.system.ssp.load_system`) and
   written to ``build/<System>.ssp`` as ``SystemStructure.ssd`` plus ``resources/<Model>.fmu`` of
   its components, with the scenarios and controller configurations of ``scenarios.toml`` as SSV
   parameter sets and one SSD variant per pair (:mod:`cosim.study.parameter_sets`, each checked
   against the SSP 1.0 schema); every SSD of the archive is :func:`packed_ssd` of its source: each
   component described by its FMU's model description (:func:`unitdecl.ssd.described_ssd`), every
   connector with its FMU's unit and the SSP unit definitions (:mod:`cosim.system.ssd_units`).

Nothing here writes a tracked file other than a unit README whose content changed; the design
report is written by the report layer (:mod:`cosim.study.design_report`).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fmpy.ssp.ssd import validate_tree
from lxml import etree

from cosim.study import parameter_sets
from cosim.system.ssd_units import ssd_with_units
from cosim.system.ssp import SSD_NS, SSPError, load_system
from unitdecl import UnitDecl, UnitDeclError, discover_units
from unitdecl.checks import (  # noqa: F401
    _check_bounds,
    check_model_description,
    fmu_variables,
    read_model_description_xml,
    validate,
)
from unitdecl.documentation import check_documentation, stage_documentation
from unitdecl.fmu_stage import (
    annotate_fmu,
    build_env,
    bundle_names,
    pythonfmu_command,
    source_hash,
    stage_sources,
)
from unitdecl.readme import update_readme
from unitdecl.ssd import described_ssd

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
    """A declared unit (:class:`unitdecl.UnitDecl`) with its place in this build tree."""

    decl: UnitDecl

    def __getattr__(self, name: str) -> Any:  # model, script, timing, block_class(), ...
        if name == "decl" or name.startswith("__"):  # not yet set (copy, pickle): no recursion
            raise AttributeError(name)
        return getattr(self.decl, name)

    @property
    def fmu_path(self) -> Path:
        """Where the built FMU goes (``build/fmus/<Model>.fmu``)."""
        return FMU_DIR / f"{self.decl.model}.fmu"


def units() -> tuple[Unit, ...]:
    """The units declared under ``components/`` of this tree (raises :class:`UnitDeclError`)."""
    return tuple(Unit(d) for d in discover_units(COMPONENTS))


def __getattr__(name: str) -> Any:  # module attributes computed on use (PEP 562)
    if name == "UNITS":
        return units()
    if name == "UNIT_BY_NAME":
        return {u.model: u for u in units()}
    raise AttributeError(name)


# -- stamps --------------------------------------------------------------------------------------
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


# -- compiled kernels ----------------------------------------------------------------------------
KERNEL_CACHE = BUILD_DIR / "kernels"
#: The flags that keep a kernel bit-identical to its Python reference (pyproject.toml,
#: ``[[tool.setuptools.ext-modules]]``), added to the interpreter's own compile flags.
KERNEL_FLAGS = ("-ffp-contract=off", "-fno-builtin-pow")
#: The compiled modules of the core: ``_<name>.<ext suffix>`` next to ``_<name>.pyx``.
_COMPILED = re.compile(r"^(_[A-Za-z0-9_]+)\.(?:cpython-[^.]+\.so|abi3\.so|so|pyx)$")
_CONFIG = ("import json, sys, sysconfig as s; print(json.dumps({'suffix': "
           "s.get_config_var('EXT_SUFFIX'), 'cc': s.get_config_var('CC'), 'cflags': "
           "s.get_config_var('CFLAGS'), 'ccshared': s.get_config_var('CCSHARED'), "
           "'include': s.get_paths()['include'], 'version': list(sys.version_info[:2])}))")


def interpreters() -> list[dict[str, Any]]:
    """The CPython interpreters of this machine from 3.11 on other than the running one (on
    ``PATH`` as ``python3.N`` and under ``~/.pyenv/versions``), one per extension suffix, each
    with its build configuration (``suffix``, ``cc``, ``cflags``, ``ccshared``, ``include``)."""
    candidates = [Path(p) for n in range(11, 20) if (p := shutil.which(f"python3.{n}"))]
    pyenv = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    candidates += sorted(pyenv.glob("3.1[1-9]*/bin/python3.1[1-9]"))
    own = {sysconfig_suffix()}
    found = []
    for exe in candidates:
        try:
            proc = subprocess.run([str(exe), "-c", _CONFIG], capture_output=True, text=True,
                                  timeout=60)
            config = json.loads(proc.stdout) if proc.returncode == 0 else None
        except (OSError, ValueError, subprocess.TimeoutExpired):
            config = None
        if (not isinstance(config, dict) or config["suffix"] in own
                or tuple(config["version"]) < (3, 11)
                or not (Path(config["include"]) / "Python.h").is_file()):
            continue
        own.add(config["suffix"])
        found.append(config)
    return found


def sysconfig_suffix() -> str:
    """The extension suffix of the running interpreter (the in-place build's)."""
    import sysconfig
    return str(sysconfig.get_config_var("EXT_SUFFIX"))


def compile_kernel(name: str, config: dict[str, Any]) -> Path | None:
    """``name`` compiled for the interpreter of ``config`` from the C the in-place build
    generated (``components/hsvl1/<name>.c``), cached in ``build/kernels/``; ``None`` when there
    is no C source or the compiler fails (the FMU then lacks that kernel on that Python)."""
    source = CORE_DIR / f"{name}.c"
    if not source.is_file():
        return None
    cmd = [*config["cc"].split(), *config["cflags"].split(), *config["ccshared"].split(),
           *KERNEL_FLAGS, "-I", config["include"], "-shared", str(source), "-o"]
    key = hashlib.sha256(source.read_bytes() + json.dumps(cmd).encode()).hexdigest()
    target = KERNEL_CACHE / key[:16] / f"{name}{config['suffix']}"
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(target.name + ".tmp")
    proc = subprocess.run([*cmd, str(tmp)], capture_output=True, text=True)
    if proc.returncode != 0:
        print(f"warning  {name}{config['suffix']} not compiled: {proc.stderr[-500:]}",
              file=sys.stderr)
        return None
    os.replace(tmp, target)
    return target


def bundle_kernels(pkg_dir: Path, needed: Sequence[str],
                   configs: Sequence[dict[str, Any]]) -> list[str]:
    """Keep in the staged core ``pkg_dir`` only the compiled modules ``needed`` (a block's
    ``KERNELS``), add them for the other interpreters ``configs``, strip their debug information;
    the names of the compiled files bundled."""
    for path in sorted(pkg_dir.iterdir()):
        match = _COMPILED.match(path.name)
        if match and match.group(1) not in needed:
            path.unlink()
    for name in needed:
        for config in configs:
            built = compile_kernel(name, config)
            if built is not None:
                shutil.copyfile(built, pkg_dir / built.name)
    bundled = sorted(p.name for p in pkg_dir.iterdir() if p.suffix == ".so")
    strip = shutil.which("strip")
    if strip and bundled:
        subprocess.run([strip, "--strip-debug", *(str(pkg_dir / n) for n in bundled)],
                       capture_output=True)
    return bundled


# -- build ---------------------------------------------------------------------------------------
def build_unit(unit: Unit, digest: str) -> None:
    """Run ``pythonfmu build`` for one unit in a subprocess, annotate and move the FMU into place.

    Raises
    ------
    RuntimeError
        When staging or the build fails (the build's output is included).
    """
    FMU_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"fmu_{unit.model}_", dir=BUILD_DIR) as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        script, pkg_dir = stage_sources(unit.decl, digest, CORE_DIR, stage)
        bundle_kernels(pkg_dir, unit.block_class().KERNELS, _interpreter_configs())
        proc = subprocess.run(pythonfmu_command(unit.decl, script, Path(tmp), pkg_dir), cwd=ROOT,
                              env=build_env(stage), capture_output=True, text=True)
        built = Path(tmp) / f"{unit.model}.fmu"
        if proc.returncode != 0 or not built.exists():
            raise RuntimeError(f"pythonfmu build of {unit.model} failed (exit {proc.returncode}):\n"
                               f"{proc.stdout}\n{proc.stderr}")
        annotate_fmu(built, unit.timing)
        os.replace(built, unit.fmu_path)


_CONFIGS: list[dict[str, Any]] | None = None


def _interpreter_configs() -> list[dict[str, Any]]:
    """:func:`interpreters`, found once per build."""
    global _CONFIGS
    if _CONFIGS is None:
        _CONFIGS = interpreters()
    return _CONFIGS


def stale_reason(unit: Unit, digest: str, stamp: object) -> str | None:
    """Why the built FMU of ``unit`` cannot be reused, or ``None`` when it can (docs/running.md,
    ``make fmus``).

    The FMU is reused only when it exists, its stamp records the current source hash, the archive
    opens and its members pass their CRC check, it holds the per-build slave module and package
    (:func:`unitdecl.fmu_stage.bundle_names`), and its SHA-256 equals the one recorded when it was
    built.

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
    package, module = bundle_names(unit.decl, digest, CORE_DIR.name)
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


def _build_and_validate(unit: Unit, stamps: dict[str, dict[str, str]], force: bool) -> list[str]:
    """Build ``unit`` if needed (updating ``stamps``), validate it, refresh its README.

    Raises
    ------
    RuntimeError
        When the build fails.
    """
    digest = source_hash(unit.decl, CORE_DIR)
    reason = "--force" if force else stale_reason(unit, digest, stamps.get(unit.model))
    if reason is None:
        print(f"skipped  {unit.model:<20} (up to date, archive verified)")
    else:
        t0 = time.perf_counter()
        try:
            build_unit(unit, digest)
        except RuntimeError:
            stamps.pop(unit.model, None)
            _save_stamps(stamps)
            raise
        package, module = bundle_names(unit.decl, digest, CORE_DIR.name)
        stamps[unit.model] = {"source": digest, "fmu_sha256": file_sha256(unit.fmu_path),
                              "package": package, "module": module}
        _save_stamps(stamps)
        print(f"built    {unit.model:<20} -> {unit.fmu_path.relative_to(ROOT)} "
              f"({reason}; {time.perf_counter() - t0:.1f} s)")
    if stage_documentation(unit.decl, unit.fmu_path) and unit.model in stamps:
        stamps[unit.model]["fmu_sha256"] = file_sha256(unit.fmu_path)
        _save_stamps(stamps)
        print(f"documented {unit.model:<18} (documentation/index.html, description)")
    found = check_model_description(unit.decl, read_model_description_xml(unit.fmu_path))
    found += check_documentation(unit.decl, unit.fmu_path)
    found += [f"{unit.model}: {p}" for p in validate(unit.fmu_path)]
    print(f"{'valid   ' if not found else 'INVALID '} {unit.model:<20} "
          f"({len(found)} problem{'s' if len(found) != 1 else ''})")
    if update_readme(unit.decl):
        print(f"updated  {unit.decl.readme_path.relative_to(ROOT)}")
    return found


# -- pack ----------------------------------------------------------------------------------------
def check_ssd(ssd: Path, fmus: dict[str, Path]) -> list[str]:
    """Check an SSD against the SSP 1.0 schema and the FMUs it references.

    The SSD is parsed by :func:`cosim.system.ssp.load_system` (which refuses duplicate names,
    unknown elements in connections and inputs fed twice). Then every component's ``source`` must be
    ``resources/<model>.fmu`` of a known FMU; every connector a variable of that FMU with the same
    causality; every connection must run from an output (or calculated parameter) to an input (or
    parameter); the system must have no system-level connectors (libcosim refuses them) and an
    ``ssd:DefaultExperiment``.

    Parameters
    ----------
    ssd : Path
        The ``.ssd`` file to check.
    fmus : dict
        Model name -> FMU path.

    Returns
    -------
    list of str
        Problems found.
    """
    problems: list[str] = []
    try:
        tree = etree.parse(str(ssd)).getroot()
    except (OSError, etree.XMLSyntaxError) as exc:
        return [f"{ssd.name}: cannot parse: {exc}"]
    try:
        validate_tree(tree, "SystemStructureDescription.xsd")
    except Exception as exc:  # fmpy raises a plain Exception with the schema errors
        problems.append(f"{ssd.name}: {exc}")
    ns = {"ssd": SSD_NS}
    if tree.find("ssd:System/ssd:Connectors", ns) is not None:
        problems.append(f"{ssd.name}: system-level connectors present (libcosim refuses them)")
    if tree.find("ssd:DefaultExperiment", ns) is None:
        problems.append(f"{ssd.name}: no ssd:DefaultExperiment")
    try:
        system = load_system(ssd, require_fmus=False)
    except SSPError as exc:
        return problems + [str(exc)]
    kinds: dict[tuple[str, str], str] = {}
    for comp in system.components:
        model = comp.model_name
        if comp.source != f"resources/{model}.fmu" or model not in fmus:
            problems.append(f"{ssd.name}: component {comp.name} has source {comp.source!r}, not "
                            "an FMU of the project")
            continue
        variables = fmu_variables(fmus[model])
        for cname, kind in comp.connectors.items():
            if cname not in variables:
                problems.append(f"{ssd.name}: {comp.name}.{cname} is not a variable of "
                                f"{model}.fmu")
            elif variables[cname] != kind:
                problems.append(f"{ssd.name}: {comp.name}.{cname} has kind {kind!r} but "
                                f"causality {variables[cname]!r} in {model}.fmu")
            kinds[(comp.name, cname)] = kind
    for con in system.connections:
        start = (con.start_element, con.start_connector)
        end = (con.end_element, con.end_connector)
        sk, ek = kinds.get(start), kinds.get(end)
        if sk not in ("output", "calculatedParameter"):
            problems.append(f"{ssd.name}: connection start {start[0]}.{start[1]} is "
                            f"{sk or 'not a declared connector'}, not an output")
        if ek not in ("input", "parameter"):
            problems.append(f"{ssd.name}: connection end {end[0]}.{end[1]} is "
                            f"{ek or 'not a declared connector'}, not an input")
    return problems


def ssd_models(ssd: Path) -> list[str]:
    """Model names of the components of an SSD (from their ``source`` file names), sorted, unique.

    Raises
    ------
    cosim.system.ssp.SSPError
        When the SSD cannot be read.
    """
    return sorted({c.model_name for c in load_system(ssd, require_fmus=False).components})


def packed_ssd(ssd: bytes, fmus: dict[str, Path]) -> bytes:
    """An SSD (its bytes) as the archive carries it: each component described by its FMU
    (:func:`unitdecl.ssd.described_ssd`), each connector with its FMU's unit and the SSP unit
    definitions (:func:`cosim.system.ssd_units.ssd_with_units`)."""
    return ssd_with_units(described_ssd(ssd, fmus), fmus)


def write_ssp(ssd: Path, fmus: dict[str, Path], target: Path,
              extra: dict[str, bytes] | None = None) -> None:
    """Write the SSP archive ``target`` (``SystemStructure.ssd``, ``extra`` members, the FMUs)
    atomically."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_suffix(".ssp.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", packed_ssd(ssd.read_bytes(), fmus))
        for name, data in sorted((extra or {}).items()):
            z.writestr(name, packed_ssd(data, fmus) if name.endswith(".ssd") else data)
        for model, path in sorted(fmus.items()):
            z.write(path, f"resources/{model}.fmu", compress_type=zipfile.ZIP_STORED)
    os.replace(tmp, target)


def _parameter_sets(ssd: Path, fmus: dict[str, Path], found: list[str]
                    ) -> tuple[dict[str, bytes], list[str]]:
    """The SSV parameter sets and SSD variants of ``ssd`` (:mod:`cosim.study.parameter_sets`),
    each variant and set checked against the SSP 1.0 schema; ``found`` plus their problems."""
    if found:
        return {}, found
    model_of = {c.name: c.model_name for c in load_system(ssd, require_fmus=False).components}
    try:
        extra = parameter_sets.archive_members(
            ssd, parameter_sets.fmu_variable_types(fmus, model_of))
    except parameter_sets.ParameterSetError as exc:
        return {}, [f"{ssd.name}: {exc}"]
    problems = []
    for name, data in extra.items():
        schema = ("SystemStructureParameterValues.xsd" if name.endswith(".ssv")
                  else "SystemStructureDescription.xsd")
        try:
            validate_tree(etree.fromstring(data), schema)
        except Exception as exc:
            problems.append(f"{ssd.name}: {name}: {exc}")
    return extra, problems


def pack_systems(all_fmus: dict[str, Path]) -> list[str]:
    """Check and pack every ``components/*.ssd`` into ``build/<stem>.ssp``; return the problems."""
    problems: list[str] = []
    for ssd in sorted(COMPONENTS.glob("*.ssd")):
        try:
            models = ssd_models(ssd)
        except SSPError as exc:
            problems.append(str(exc))
            continue
        unknown = [m for m in models if m not in all_fmus]
        if unknown:
            problems.append(f"{ssd.name}: components of no declared unit: {', '.join(unknown)}")
            continue
        fmus = {m: all_fmus[m] for m in models}
        found = check_ssd(ssd, fmus)
        problems += found
        # the scenarios and configurations of scenarios.toml as SSV parameter sets and variants
        extra, found = _parameter_sets(ssd, fmus, found)
        if not found:
            target = BUILD_DIR / f"{ssd.stem}.ssp"
            write_ssp(ssd, fmus, target, extra)
            print(f"packed   {target.relative_to(ROOT)}")
    return problems


# -- main ----------------------------------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--force", action="store_true", help="rebuild every FMU")
    parser.add_argument("--only", default="",
                        help="comma-separated model names to consider (default: every unit)")
    parser.add_argument("--no-ssp", action="store_true", help="do not write the SSP archives")
    args = parser.parse_args(argv)
    try:
        declared = units()
    except UnitDeclError as exc:
        print(f"build_fmus: {exc}", file=sys.stderr)
        return 2
    by_name = {u.model: u for u in declared}
    names = [n for n in args.only.split(",") if n] or list(by_name)
    unknown = [n for n in names if n not in by_name]
    if unknown:
        print(f"build_fmus: unknown model name(s) {', '.join(unknown)} (declared: "
              f"{', '.join(by_name)})", file=sys.stderr)
        return 2
    stamps = _load_stamps()
    problems: list[str] = []
    for name in names:
        try:
            problems += _build_and_validate(by_name[name], stamps, args.force)
        except (RuntimeError, UnitDeclError) as exc:
            print(str(exc), file=sys.stderr)
            return 1
    if not args.no_ssp and len(names) == len(declared):
        problems += pack_systems({u.model: u.fmu_path for u in declared})
    for p in problems:
        print(f"problem: {p}", file=sys.stderr)
    if problems:
        print(f"build_fmus: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

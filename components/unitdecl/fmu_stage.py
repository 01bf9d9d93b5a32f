"""Everything that shapes a unit's FMU, and nothing else (its source is part of the FMU hash).

* :func:`source_hash`: SHA-256 over what goes into the FMU: the unit's FMU-relevant declaration
  (:meth:`~unitdecl.declaration.UnitDecl.fmu_fields`, not the README prose), its host requirements
  (:func:`unitdecl.host.requirements_json`), its slave script, the core package files, this
  module's source and the pythonfmu version. (The documentation, generated from the prose, is
  staged into a built FMU without rebuilding it: :mod:`unitdecl.documentation`.)
* :func:`bundle_names` / :func:`stage_sources`: the per-build names of the bundled core package and
  slave module (docs/architecture.md, "Isolated code per FMU": no two different FMUs, and no FMU
  and the host's installed core, share a module in one process; the core must import itself
  relatively, :func:`absolute_core_imports`).
* :func:`pythonfmu_command`: the ``pythonfmu build`` command line.
* :func:`vendor_annotation` / :func:`annotate_fmu`: the unit's declared timing in the model
  description, ``<VendorAnnotations><Tool name="hypersonic-l1-cosim"><Unit timing="..."/></Tool>
  </VendorAnnotations>``, placed where the FMI 2.0 schema orders it (after ``DefaultExperiment``,
  before ``ModelVariables``); :func:`annotate_fmu` also adds the hash-checked bytecode of the
  bundled Python sources (:func:`bytecode_member`), so a host does not compile them in every
  process.
"""

from __future__ import annotations

import ast
import fnmatch
import hashlib
import importlib.util
import json
import os
import py_compile
import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Iterable
from pathlib import Path

import pythonfmu

from .declaration import TIMINGS, UnitDecl
from .host import requirements_json

#: ``name`` of the ``VendorAnnotations/Tool`` element the build writes.
TOOL_NAME = "hypersonic-l1-cosim"
#: Files of the core package that do not go into an FMU: byte code, and the C file Cython generates
#: from ``_rk4_kernel.pyx`` (the FMU carries the source and the compiled module).
NOT_BUNDLED = ("__pycache__", "*.pyc", "*.c")


def _bundled(path: Path, core_dir: Path) -> bool:
    rel = path.relative_to(core_dir)
    return not any(part == "__pycache__" for part in rel.parts) and not any(
        fnmatch.fnmatch(path.name, pat) for pat in NOT_BUNDLED)


def iter_core_files(core_dir: Path) -> Iterable[Path]:
    """The files of the core package that are bundled into every FMU, sorted."""
    for path in sorted(core_dir.rglob("*")):
        if path.is_file() and _bundled(path, core_dir):
            yield path


def source_hash(unit: UnitDecl, core_dir: Path) -> str:
    """Hash of everything that goes into (or shapes) the unit's FMU.

    Parameters
    ----------
    unit : UnitDecl
        The unit.
    core_dir : Path
        The core package folder that is bundled (``components/hsvl1``).

    Returns
    -------
    str
        Hex SHA-256 over the pythonfmu version, this module's source, the unit's
        :meth:`~unitdecl.declaration.UnitDecl.fmu_fields`, its slave script and the core package
        files (each with its path relative to the components folder). README prose is not covered:
        editing a unit's summary rebuilds its README only.
    """
    h = hashlib.sha256()
    h.update(f"pythonfmu {pythonfmu.__version__}\n".encode())
    h.update(Path(__file__).read_bytes() + b"\0")
    h.update(json.dumps(unit.fmu_fields(), sort_keys=True).encode() + b"\0")
    h.update(requirements_json(unit).encode() + b"\0")
    base = core_dir.parent
    for path in (unit.script_path, *iter_core_files(core_dir)):
        h.update(str(path.relative_to(base)).encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def bundle_names(unit: UnitDecl, digest: str, core_name: str = "hsvl1") -> tuple[str, str]:
    """Per-build names of the bundled core package and of the slave module.

    PythonFMU runs every unit inside the host's interpreter, where modules are cached by name: a
    second FMU (or a second build of the same unit, or the host's installed core) would otherwise
    share the first one's code. Both names carry the unit's source hash.

    Returns
    -------
    tuple of str
        ``(package, module)``, e.g. ``("hsvl1_0123456789ab", "hsvl1_slave_l1_pitch_0123456789ab")``.
    """
    tag = digest[:12]
    return f"{core_name}_{tag}", f"{Path(unit.script).stem}_{tag}"


def absolute_core_imports(source: str, filename: str, core_name: str = "hsvl1") -> list[str]:
    """``import <core>...`` / ``from <core>... import`` statements of a source, as ``file:line``."""
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        names = ([node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0
                 else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
        if any(n.split(".")[0] == core_name for n in names):
            found.append(f"{filename}:{node.lineno}")
    return found


def stage_sources(unit: UnitDecl, digest: str, core_dir: Path, stage: Path) -> tuple[Path, Path]:
    """Write the slave script and the core package under their per-build names into ``stage``.

    The script's ``from <core>... import`` lines are pointed at the per-build package; the core is
    copied unchanged (its imports are relative), with the unit's host requirements added
    (``host_requirements.json``, read by the core's ``host`` module when it is imported).

    Returns
    -------
    tuple of Path
        ``(script, package directory)``.

    Raises
    ------
    RuntimeError
        When the core imports itself absolutely, or a script import cannot be redirected.
    """
    core = core_dir.name
    package, module = bundle_names(unit, digest, core)
    pkg_dir = stage / package
    shutil.copytree(core_dir, pkg_dir, ignore=shutil.ignore_patterns(*NOT_BUNDLED))
    (pkg_dir / "host_requirements.json").write_text(requirements_json(unit), encoding="utf-8")
    leaks = [hit for f in sorted(pkg_dir.rglob("*.py"))
             for hit in absolute_core_imports(f.read_text(), f"{core}/{f.relative_to(pkg_dir)}",
                                              core)]
    if leaks:
        raise RuntimeError(f"{unit.model}: the core imports {core} absolutely at "
                           f"{', '.join(leaks)}; use relative imports inside the package")
    text = unit.script_path.read_text()
    lines = text.splitlines(keepends=True)
    for hit in absolute_core_imports(text, unit.script, core):
        i = int(hit.rsplit(":", 1)[1]) - 1
        lines[i] = lines[i].replace(f"from {core}", f"from {package}", 1)
    script = stage / f"{module}.py"
    script.write_text("".join(lines))
    left = absolute_core_imports(script.read_text(), unit.script, core)
    if left:
        raise RuntimeError(f"{unit.model}: cannot point {', '.join(left)} at {package} (write the "
                           f"slave script's core imports as 'from {core}... import ...')")
    return script, pkg_dir


def pythonfmu_command(unit: UnitDecl, script: Path, dest: Path, pkg_dir: Path) -> list[str]:
    """The ``python -m pythonfmu build`` command line of a staged unit."""
    cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(dest),
           "--handle-state", "--serialize-state"]
    if not unit.variable_step:
        cmd.append("--no-variable-step")
    return cmd + [str(pkg_dir)]


def build_env(stage: Path) -> dict[str, str]:
    """Environment of the ``pythonfmu build`` subprocess (the stage first on ``PYTHONPATH``)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(stage)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def vendor_annotation(timing: str) -> str:
    """The ``VendorAnnotations`` element declaring a unit's timing (one line of XML)."""
    if timing not in TIMINGS:
        raise ValueError(f"timing must be one of {', '.join(TIMINGS)}, got {timing!r}")
    return (f'<VendorAnnotations><Tool name="{TOOL_NAME}"><Unit timing="{timing}"/></Tool>'
            "</VendorAnnotations>")


def annotate_model_description(xml: bytes, timing: str) -> bytes:
    """Insert :func:`vendor_annotation` before ``<ModelVariables`` (FMI 2.0 schema order).

    Text insertion, so that the rest of PythonFMU's model description stays byte for byte.

    Raises
    ------
    RuntimeError
        When the description already has ``VendorAnnotations`` or has no ``ModelVariables``.
    """
    text = xml.decode("utf-8")
    if "<VendorAnnotations" in text:
        raise RuntimeError("the model description already has VendorAnnotations")
    pos = text.find("<ModelVariables")
    if pos < 0:
        raise RuntimeError("the model description has no ModelVariables")
    line_start = text.rfind("\n", 0, pos) + 1
    indent = text[line_start:pos] if not text[line_start:pos].strip() else ""
    out = text[:pos] + vendor_annotation(timing) + ("\n" + indent if indent or line_start
                                                    else "") + text[pos:]
    ET.fromstring(out.encode("utf-8"))  # still well-formed
    return out.encode("utf-8")


def bytecode_member(name: str, source: bytes, work: Path) -> tuple[str, bytes] | None:
    """The ``__pycache__`` member of a Python source member of an FMU's ``resources/``, or
    ``None`` for any other member.

    A host unpacks an FMU into a fresh directory, so without these every process compiled the
    bundled core again for each FMU (about 0.05 s per FMU, docs/benchmarks.md). The bytecode is
    hash-checked (``PycInvalidationMode.CHECKED_HASH``): the host's import system uses it only if
    the source beside it hashes to the recorded value (unpacking does not keep file dates), and
    only a host of the same Python version (cache tag) reads it at all; any other host compiles
    the source as before.

    Parameters
    ----------
    name : str
        The member's name in the archive (``resources/.../x.py``).
    source : bytes
        Its content.
    work : Path
        A scratch directory.
    """
    if not (name.startswith("resources/") and name.endswith(".py")):
        return None
    src = work / "member.py"
    src.write_bytes(source)
    out = work / "member.pyc"
    py_compile.compile(str(src), cfile=str(out), dfile=name, doraise=True,
                       invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
    return importlib.util.cache_from_source(name), out.read_bytes()


def annotate_fmu(fmu: Path, timing: str) -> None:
    """Rewrite ``fmu`` in place with :func:`annotate_model_description` applied and the bytecode
    of every Python source in ``resources/`` added (:func:`bytecode_member`); every other member
    is copied unchanged (same name, date, compression and order)."""
    tmp = fmu.with_suffix(".annotating")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w") as dst, \
            tempfile.TemporaryDirectory(prefix="hsvl1-pyc-") as work:
        names = set(src.namelist())
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = annotate_model_description(data, timing)
            dst.writestr(info, data, compress_type=info.compress_type)
            pyc = bytecode_member(info.filename, data, Path(work))
            if pyc is not None and pyc[0] not in names:
                member = zipfile.ZipInfo(pyc[0], date_time=info.date_time)
                member.external_attr = info.external_attr
                dst.writestr(member, pyc[1], compress_type=zipfile.ZIP_DEFLATED)
    os.replace(tmp, fmu)


def read_unit_timing(fmu: Path) -> str | None:
    """The ``timing`` of the project's vendor annotation in an FMU, or ``None`` without one."""
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    unit = root.find(f"VendorAnnotations/Tool[@name='{TOOL_NAME}']/Unit")
    return None if unit is None else unit.get("timing")

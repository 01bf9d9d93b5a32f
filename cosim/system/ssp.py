"""Read an SSP 1.0 archive (or a bare ``SystemStructure.ssd``) into a system description.

Only the part of SSP 1.0 that this project uses is supported: one ``ssd:System`` whose elements are
FMU components (``ssd:Component`` with a ``source``), connections between component connectors,
optional inline parameter bindings (``ssv:ParameterSet``) and ``ssd:DefaultExperiment``. Anything
else that would change the meaning of the system (nested systems, system-level connectors used by a
connection, external parameter files that are missing) is refused with :class:`SSPError`.

An ``.ssp`` archive is extracted once per process (through the per-user cache of
:mod:`cosim.system.unpack_cache`, or into a private temporary directory that lives until the process
exits: PythonFMU modules keep pointing at the directory they were first loaded from, see
``docs/pythonfmu-notes.md``). Before anything is read, the file must be a regular file (a FIFO, a
device such as ``/dev/zero`` or a directory is refused), and an archive must stay within the
limits of :mod:`cosim.system.archives` (members, each member's and the total uncompressed size, the
FMUs it holds included); a bare SSD, and a parameter file it names, is read only up to the
member limit.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import threading
import xml.etree.ElementTree as ET
import zipfile
import zlib
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path, PurePosixPath

from cosim.common.types import StartValue
from cosim.system import archives
from cosim.system.unpack_cache import unpacked

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSD_FILE = "SystemStructure.ssd"
#: Name of the project's tool: the ``Tool`` of the FMUs' ``VendorAnnotations`` and the ``type`` of
#: the SSD's component annotations (``<Unit timing="sampled|continuous"/>``).
TOOL_ANNOTATION = "hypersonic-l1-cosim"
_SSC = f"{{{SSC_NS}}}"

_SSD = f"{{{SSD_NS}}}"
_SSV = f"{{{SSV_NS}}}"


class SSPError(ValueError):
    """The SSP archive or SSD is missing, unreadable or describes something not supported.

    The message is one line and names the file and the offending element.
    """


@dataclass(frozen=True)
class Component:
    """One FMU component of the system.

    Attributes
    ----------
    name : str
        Component (instance) name in the SSD.
    source : str
        The ``source`` attribute as written (relative to the SSP root).
    path : pathlib.Path
        Resolved path of the FMU file.
    model_name : str
        Model name, taken from the FMU file name (``resources/Foo.fmu`` gives ``Foo``); the FMI
        engine checks it against the model description.
    connectors : dict of str to str
        Connector name to kind (``input``, ``output``, ``parameter``, ``calculatedParameter``) as
        declared in the SSD (may be empty when the SSD declares none).
    start_values : dict of str to bool, int or float
        Values from inline parameter bindings.
    timing : str
        ``"sampled"`` | ``"continuous"`` from the component's annotation of type
        :data:`TOOL_ANNOTATION` (``<Unit timing="..."/>``), empty when the SSD declares none (see
        :mod:`cosim.system.declarations` for how the engines resolve a unit's timing).
    link : bool
        ``<Unit ... role="link"/>`` in that annotation: the component models a property of a
        connection (a delay), not a simulator running beside the others; in the Jacobi scheme its
        consumers read its outputs of the same step (:func:`cosim.engine.schedule.run_loop`).
    connector_types : dict of str to str
        Connector name to its type element as declared in the SSD (``Real``, ``Integer``,
        ``Boolean``, ...; absent where the connector declares none), checked against the unit by
        :func:`cosim.cli.validation.check_connectors`.
    """

    name: str
    source: str
    path: Path
    model_name: str
    connectors: dict[str, str] = field(default_factory=dict)
    start_values: dict[str, StartValue] = field(default_factory=dict)
    timing: str = ""
    link: bool = False
    connector_types: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """A connection ``start_element.start_connector -> end_element.end_connector``."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str

    def __str__(self) -> str:
        return (f"{self.start_element}.{self.start_connector} -> "
                f"{self.end_element}.{self.end_connector}")


@dataclass(frozen=True)
class DefaultExperiment:
    """``ssd:DefaultExperiment``; ``None`` where the SSD gives no value."""

    start_time: float | None = None
    stop_time: float | None = None


@dataclass(frozen=True)
class SystemDescription:
    """A parsed system: components, connections and default experiment.

    Attributes
    ----------
    name : str
        System name.
    origin : pathlib.Path
        The ``.ssp`` or ``.ssd`` the description was read from.
    components : tuple of Component
        In SSD order.
    connections : tuple of Connection
        In SSD order.
    default_experiment : DefaultExperiment
    """

    name: str
    origin: Path
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    default_experiment: DefaultExperiment = DefaultExperiment()

    def component(self, name: str) -> Component:
        """Return the component called ``name`` (or, failing that, the one of that model name).

        Raises
        ------
        KeyError
            If there is no such component, or the model name is ambiguous.
        """
        for c in self.components:
            if c.name == name:
                return c
        matches = [c for c in self.components if c.model_name == name]
        if len(matches) == 1:
            return matches[0]
        raise KeyError(name)

    def has_component(self, name: str) -> bool:
        """True if :meth:`component` finds ``name``."""
        try:
            self.component(name)
        except KeyError:
            return False
        return True

    def without(self, names: Iterable[str]) -> SystemDescription:
        """Return the system with the named components (names or model names) and their connections
        removed; the inputs they fed keep their start values.

        Names that are not in the system are ignored, so the baseline configuration can be derived
        from a system that has already lost some of its augmenters.
        """
        drop = {self.component(n).name for n in names if self.has_component(n)}
        return replace(
            self,
            components=tuple(c for c in self.components if c.name not in drop),
            connections=tuple(k for k in self.connections
                              if k.start_element not in drop and k.end_element not in drop),
        )


# -- loading -------------------------------------------------------------------------------------

_EXTRACT_LOCK = threading.Lock()
_EXTRACTED: dict[tuple[str, int, int], Path] = {}
_TEMP_DIRS: list[Path] = []


def _cleanup() -> None:
    for d in _TEMP_DIRS:
        shutil.rmtree(d, ignore_errors=True)


atexit.register(_cleanup)


def process_temp_dir(prefix: str) -> Path:
    """A temporary directory removed when this process exits (not before)."""
    d = Path(tempfile.mkdtemp(prefix=prefix))
    _TEMP_DIRS.append(d)
    return d


def _extract_ssp(path: Path, st: os.stat_result) -> Path:
    """The SSP unpacked, once per process and, through :mod:`cosim.system.unpack_cache`, once per
    user for the same archive contents (the SSP's FMUs checked with it before anything is
    written)."""
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    with _EXTRACT_LOCK:
        if key not in _EXTRACTED:
            try:
                target = unpacked(path, f"ssp-{path.stem}-",
                                  lambda: process_temp_dir("hsvl1-ssp-"),
                                  check=archives.Archive.check_nested)
            except archives.InputError as exc:
                raise SSPError(str(exc)) from None
            except (zipfile.BadZipFile, OSError, EOFError, ValueError, zlib.error) as exc:
                raise SSPError(f"{path}: the SSP archive is corrupt ({type(exc).__name__}: "
                               f"{exc})") from None
            _EXTRACTED[key] = target
        return _EXTRACTED[key]


def _kind(origin: Path) -> tuple[str, os.stat_result]:
    """``("zip" | "damaged-zip" | "text", stat)`` of the regular file ``origin``: an archive,
    a file starting with the zip signature ``PK`` whose directory cannot be read (a text file is
    read as a bare SSD instead), or anything else.

    Raises
    ------
    SSPError
        If the file is missing, not a regular file or unreadable.
    """
    try:
        with archives.open_regular(origin) as f:
            st = os.fstat(f.fileno())
            head = f.read(2)
            f.seek(0)
            if zipfile.is_zipfile(f):
                return "zip", st
    except FileNotFoundError:
        raise SSPError(f"{origin}: no such SSP/SSD file") from None
    except archives.InputError as exc:
        raise SSPError(str(exc)) from None
    except OSError as exc:
        raise SSPError(f"{origin}: cannot read it: {exc.strerror or exc}") from None
    return ("damaged-zip" if head == b"PK" else "text"), st


def load_system(path: str | os.PathLike[str], *, require_fmus: bool = True) -> SystemDescription:
    """Read an ``.ssp`` archive or an ``.ssd`` file.

    Parameters
    ----------
    path : path-like
        ``.ssp`` (zip with ``SystemStructure.ssd`` and the FMUs under ``resources/``) or an ``.ssd``
        whose component sources are relative to the SSD's directory; a regular file either way.
    require_fmus : bool
        Check that every component's FMU file exists (the direct engine does not need them).

    Returns
    -------
    SystemDescription

    Raises
    ------
    SSPError
        If the file is missing, not a regular file, beyond a limit of :mod:`cosim.system.archives`,
        unreadable, malformed or refers to FMUs that do not exist.
    """
    origin = Path(path)
    kind, st = _kind(origin)
    if kind == "zip":
        root = _extract_ssp(origin, st)
        ssd = root / SSD_FILE
    elif kind == "damaged-zip":
        raise SSPError(f"{origin}: the SSP archive is corrupt or truncated (a zip file whose "
                       "directory cannot be read)")
    else:
        root, ssd = origin.parent, origin
    if not ssd.is_file():
        raise SSPError(f"{origin}: contains no {SSD_FILE}")
    try:
        text = archives.read_bounded(ssd, label=str(origin) if ssd == origin else
                                     f"{origin}: {SSD_FILE}")
    except archives.InputError as exc:
        raise SSPError(str(exc)) from None
    except OSError as exc:
        raise SSPError(f"{origin}: cannot read {ssd.name}: {exc.strerror}") from None
    return parse_ssd(text, root=root, origin=origin, require_fmus=require_fmus)


def parse_ssd(text: bytes | str, *, root: Path, origin: Path | None = None,
              require_fmus: bool = True) -> SystemDescription:
    """Parse SSD text; component sources are resolved against ``root``.

    Raises
    ------
    SSPError
        On malformed XML, a wrong root element, missing attributes, duplicate names, connections
        to unknown components or connectors, an input fed twice or a missing FMU file.
    """
    origin = origin or root / SSD_FILE
    where = str(origin)
    try:
        top = ET.fromstring(text)
    except ET.ParseError as exc:
        raise SSPError(f"{where}: malformed XML: {exc}") from None
    if top.tag != f"{_SSD}SystemStructureDescription":
        raise SSPError(f"{where}: root element is {top.tag!r}, expected "
                       f"ssd:SystemStructureDescription (SSP 1.0 namespace {SSD_NS})")
    systems = top.findall(f"{_SSD}System")
    if len(systems) != 1:
        raise SSPError(f"{where}: expected exactly one ssd:System, found {len(systems)}")
    system = systems[0]
    sys_name = system.get("name") or top.get("name") or "system"

    components = _parse_components(system, root, where, require_fmus)
    connections = _parse_connections(system, {c.name: c for c in components}, where)

    exp = top.find(f"{_SSD}DefaultExperiment")
    default = DefaultExperiment()
    if exp is not None:
        default = DefaultExperiment(_float_attr(exp, "startTime", where),
                                    _float_attr(exp, "stopTime", where))
    return SystemDescription(sys_name, origin, tuple(components), tuple(connections), default)


def _parse_components(system: ET.Element, root: Path, where: str,
                      require_fmus: bool) -> list[Component]:
    """The system's components (at least one, unique names); nested systems and signal
    dictionaries are refused."""
    components: list[Component] = []
    elements = system.find(f"{_SSD}Elements")
    for el in (list(elements) if elements is not None else []):
        if el.tag == f"{_SSD}System":
            raise SSPError(f"{where}: nested systems are not supported")
        if el.tag != f"{_SSD}Component":
            if el.tag == f"{_SSD}SignalDictionaryReference":
                raise SSPError(f"{where}: signal dictionaries are not supported")
            continue
        components.append(_parse_component(el, root, where, require_fmus))
    if not components:
        raise SSPError(f"{where}: the system has no components")
    names = [c.name for c in components]
    for n in names:
        if names.count(n) > 1:
            raise SSPError(f"{where}: duplicate component name {n!r}")
    return components


def _parse_connections(system: ET.Element, by_name: dict[str, Component],
                       where: str) -> list[Connection]:
    """The system's connections, each between declared components and connectors, no input fed
    twice."""
    connections: list[Connection] = []
    fed: dict[tuple[str, str], Connection] = {}
    conns = system.find(f"{_SSD}Connections")
    for el in (list(conns) if conns is not None else []):
        if el.tag != f"{_SSD}Connection":
            continue
        k = _parse_connection(el, where)
        for elem, conn, role in ((k.start_element, k.start_connector, "start"),
                                 (k.end_element, k.end_connector, "end")):
            if elem not in by_name:
                raise SSPError(f"{where}: connection {k}: unknown {role} element {elem!r}")
            declared = by_name[elem].connectors
            if declared and conn not in declared:
                raise SSPError(f"{where}: connection {k}: {elem} declares no connector {conn!r}")
        end = (k.end_element, k.end_connector)
        if end in fed:
            raise SSPError(f"{where}: {k.end_element}.{k.end_connector} is fed twice "
                           f"({fed[end]} and {k})")
        fed[end] = k
        connections.append(k)
    return connections


def _float_attr(el: ET.Element, name: str, where: str) -> float | None:
    raw = el.get(name)
    if raw is None:
        return None
    try:
        return float(raw)
    except ValueError:
        raise SSPError(f"{where}: {el.tag.split('}')[-1]} {name}={raw!r} is not a number") from None


def _parse_component(el: ET.Element, root: Path, where: str, require_fmu: bool) -> Component:
    name = el.get("name")
    source = el.get("source")
    if not name:
        raise SSPError(f"{where}: an ssd:Component has no name")
    if not source:
        raise SSPError(f"{where}: component {name!r} has no source")
    ctype = el.get("type", "application/x-fmu-sharedlibrary")
    if ctype != "application/x-fmu-sharedlibrary":
        raise SSPError(f"{where}: component {name!r} has unsupported type {ctype!r}")
    rel = PurePosixPath(source.removeprefix("file:").lstrip("/") if source.startswith("file:")
                        else source)
    if rel.is_absolute() or ".." in rel.parts:
        raise SSPError(f"{where}: component {name!r} source {source!r} leaves the SSP")
    path = root.joinpath(*rel.parts)
    if require_fmu and not path.is_file():
        raise SSPError(f"{where}: FMU of component {name!r} not found: {source}")
    connectors: dict[str, str] = {}
    connector_types: dict[str, str] = {}
    cons = el.find(f"{_SSD}Connectors")
    for c in (list(cons) if cons is not None else []):
        cname, kind = c.get("name"), c.get("kind")
        if not cname or not kind:
            raise SSPError(f"{where}: component {name!r} has a connector without name or kind")
        connectors[cname] = kind
        types = [t.tag.removeprefix(_SSC) for t in c if t.tag.startswith(_SSC)]
        if types:
            connector_types[cname] = types[0]
    starts: dict[str, StartValue] = {}
    bindings = el.find(f"{_SSD}ParameterBindings")
    for b in (list(bindings) if bindings is not None else []):
        starts.update(_parse_binding(b, root, name, where))
    timing, link = _annotation(el, name, where)
    return Component(name, source, path, rel.stem, connectors, starts, timing, link,
                     connector_types)


def _annotation(el: ET.Element, name: str, where: str) -> tuple[str, bool]:
    """``(timing, link)`` of the component's :data:`TOOL_ANNOTATION` annotation
    (``<Unit timing="sampled|continuous" role="link"/>``, both attributes optional);
    ``("", False)`` without one."""
    for ann in el.findall(f"{_SSD}Annotations/{_SSC}Annotation"):
        if ann.get("type") != TOOL_ANNOTATION:
            continue
        unit = ann.find("Unit")
        if unit is None:
            raise SSPError(f"{where}: component {name!r}: annotation {TOOL_ANNOTATION} has no "
                           "Unit element")
        timing, role = unit.get("timing", ""), unit.get("role", "")
        if timing not in ("", "sampled", "continuous"):
            raise SSPError(f"{where}: component {name!r}: annotation {TOOL_ANNOTATION}: timing "
                           f"must be sampled or continuous, got {timing!r}")
        if role not in ("", "link"):
            raise SSPError(f"{where}: component {name!r}: annotation {TOOL_ANNOTATION}: role "
                           f"must be link, got {role!r}")
        return timing, role == "link"
    return "", False


def _parse_binding(b: ET.Element, root: Path, comp: str, where: str) -> dict[str, StartValue]:
    pset: ET.Element | None
    if b.get("source"):
        ref = root.joinpath(*PurePosixPath(b.get("source", "")).parts)
        if not ref.is_file():
            raise SSPError(f"{where}: component {comp!r}: "
                           f"parameter file {b.get('source')} not found")
        try:
            pset = ET.fromstring(archives.read_bounded(ref))
        except ET.ParseError as exc:
            raise SSPError(f"{ref}: malformed XML: {exc}") from None
        except (archives.InputError, OSError) as exc:
            raise SSPError(str(exc) if isinstance(exc, archives.InputError) else
                           f"{ref}: cannot read it: {exc.strerror}") from None
    else:
        values = b.find(f"{_SSD}ParameterValues")
        pset = values.find(f"{_SSV}ParameterSet") if values is not None else None
        if pset is None:
            return {}
    prefix = b.get("prefix", "")
    out: dict[str, StartValue] = {}
    params = pset.find(f"{_SSV}Parameters")
    for p in (list(params) if params is not None else []):
        pname = p.get("name")
        if not pname or len(p) == 0:
            raise SSPError(f"{where}: component {comp!r}: parameter without name or value")
        v = p[0]
        tag, raw = v.tag.split("}")[-1], v.get("value")
        if raw is None:
            raise SSPError(f"{where}: component {comp!r}: parameter {pname!r} has no value")
        try:
            if tag == "Real":
                out[prefix + pname] = float(raw)
            elif tag == "Integer":
                out[prefix + pname] = int(raw)
            elif tag == "Boolean":
                if raw not in ("true", "false", "1", "0"):
                    raise ValueError(raw)
                out[prefix + pname] = raw in ("true", "1")
            else:
                raise SSPError(f"{where}: component {comp!r}: parameter {pname!r} "
                               f"of unsupported type {tag}")
        except ValueError:
            raise SSPError(f"{where}: component {comp!r}: parameter {pname!r} has "
                           f"invalid {tag} value {raw!r}") from None
    return out


def _parse_connection(el: ET.Element, where: str) -> Connection:
    attrs = {a: el.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector")}
    if not attrs["startConnector"] or not attrs["endConnector"]:
        raise SSPError(f"{where}: a connection lacks startConnector or endConnector")
    if not attrs["startElement"] or not attrs["endElement"]:
        raise SSPError(f"{where}: connection to a system-level connector "
                       f"({attrs['startConnector']} -> {attrs['endConnector']}) is not supported")
    return Connection(attrs["startElement"], attrs["startConnector"],
                      attrs["endElement"], attrs["endConnector"])


def write_ssd(system: SystemDescription, path: str | os.PathLike[str]) -> None:
    """Write a minimal SSD for ``system`` (used by tests and tools; not a full SSP writer)."""
    ET.register_namespace("ssd", SSD_NS)
    ET.register_namespace("ssc", SSC_NS)
    top = ET.Element(f"{_SSD}SystemStructureDescription", {"version": "1.0", "name": system.name})
    sysel = ET.SubElement(top, f"{_SSD}System", {"name": system.name})
    elems = ET.SubElement(sysel, f"{_SSD}Elements")
    for c in system.components:
        ce = ET.SubElement(elems, f"{_SSD}Component",
                           {"name": c.name, "type": "application/x-fmu-sharedlibrary",
                            "source": c.source})
        if c.connectors:
            cons = ET.SubElement(ce, f"{_SSD}Connectors")
            for n, kind in c.connectors.items():
                ET.SubElement(cons, f"{_SSD}Connector", {"name": n, "kind": kind})
        if c.timing or c.link:
            anns = ET.SubElement(ce, f"{_SSD}Annotations")
            ann = ET.SubElement(anns, f"{_SSC}Annotation", {"type": TOOL_ANNOTATION})
            attrs = {"timing": c.timing} if c.timing else {}
            ET.SubElement(ann, "Unit", {**attrs, **({"role": "link"} if c.link else {})})
    conns = ET.SubElement(sysel, f"{_SSD}Connections")
    for k in system.connections:
        ET.SubElement(conns, f"{_SSD}Connection",
                      {"startElement": k.start_element, "startConnector": k.start_connector,
                       "endElement": k.end_element, "endConnector": k.end_connector})
    exp = system.default_experiment
    attrs = {}
    if exp.start_time is not None:
        attrs["startTime"] = repr(exp.start_time)
    if exp.stop_time is not None:
        attrs["stopTime"] = repr(exp.stop_time)
    ET.SubElement(top, f"{_SSD}DefaultExperiment", attrs)
    ET.indent(top)
    Path(path).write_bytes(ET.tostring(top, xml_declaration=True, encoding="UTF-8"))

"""Checks made before anything is simulated (cosim/README.md "Validation").

Every command-line value and every start value (``--set`` and the scenarios' own) is checked up
front, against the model descriptions of the FMUs in the SSP (``min``/``max``, type, settable or
connected) or, for ``--engine direct``, against the same declarations of the core blocks
(``hsvl1.block.Variable``). The system itself is checked against the same declarations: every
connection and every connector the SSD declares (:func:`check_system`). A refused value raises
:class:`~cosim.common.types.ConfigError` with one line naming the component, the variable, the value
and the allowed range; ``cosim/run.py`` turns it into exit status 2.

FMI 2 ``min``/``max`` are inclusive. A bound "> 0" on a Real is declared as the smallest positive
normal double (``hsvl1.block.POSITIVE``), "< 0" as its negative and "< 1" as the largest double
below 1 (``hsvl1.block.BELOW_ONE``); messages print them as ``> 0``, ``< 0``, ``1)``.
"""

from __future__ import annotations

import math
import numbers
import os
import socket
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from cosim.common.types import INT32_MAX, INT32_MIN, ConfigError, StartValue
from cosim.engine.schedule import split_target
from cosim.system.ssp import SSPError, SystemDescription

#: Longest horizon accepted [s]: 10^6 steps of 0.01 s (a 300-s run has 3*10^4); the time series
#: of one run is then about 0.3 GB.
T_END_MAX = 10_000.0
#: Seconds to wait for a TCP connection to ``--scheduler`` before giving up.
SCHEDULER_CONNECT_TIMEOUT = 3.0

_POSITIVE = sys.float_info.min
_BELOW_ONE = math.nextafter(1.0, 0.0)

Bounds = tuple[float | None, float | None]


def format_range(kind: str, lo: float | None, hi: float | None) -> str:
    """Human-readable allowed range of a variable of FMI type ``kind`` (``real|integer``)."""
    if kind == "integer":
        lo_i = INT32_MIN if lo is None else max(int(lo), INT32_MIN)
        hi_i = INT32_MAX if hi is None else min(int(hi), INT32_MAX)
        return f"[{lo_i}, {hi_i}]"
    if lo == _POSITIVE and hi is None:
        return "> 0"
    if hi == -_POSITIVE and lo is None:
        return "< 0"
    if hi is None and lo is not None:
        return f">= {lo:g}"
    if lo is None and hi is not None:
        return f"<= {hi:g}"
    if lo is None and hi is None:
        return "any finite number"
    left = "(0" if lo == _POSITIVE else f"[{lo:g}"
    right = "1)" if hi == _BELOW_ONE else ("0)" if hi == -_POSITIVE else f"{hi:g}]")
    return f"{left}, {right}"


def check_value(kind: str, bounds: Bounds, value: StartValue, where: str) -> None:
    """Check one start value against its FMI type and declared bounds.

    Parameters
    ----------
    kind : str
        ``real``, ``integer`` or ``boolean``.
    bounds : (min, max)
        Inclusive bounds, ``None`` where unbounded.
    value : bool, int or float
    where : str
        ``"Component.variable"`` (with the origin of the value) for the message.

    Raises
    ------
    ConfigError
        One line: the variable, the value and the allowed range.
    """
    lo, hi = bounds
    if kind == "boolean":
        if isinstance(value, bool) or value in (0, 1):
            return
        raise ConfigError(f"{where} = {value!r}: Boolean expected (true, false, 1 or 0)")
    if isinstance(value, bool):
        raise ConfigError(f"{where} = {value!r}: {kind.capitalize()} expected, not a Boolean "
                          f"(allowed {format_range(kind, lo, hi)})")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(f"{where} = {value!r} is not finite (allowed "
                          f"{format_range(kind, lo, hi)})")
    if kind == "integer":
        if x != int(x):
            raise ConfigError(f"{where} = {value!r}: Integer expected (allowed "
                              f"{format_range(kind, lo, hi)})")
        n = int(value)
        if not INT32_MIN <= n <= INT32_MAX:
            raise ConfigError(f"{where} = {n} does not fit an FMI Integer (32 bits, allowed "
                              f"{format_range(kind, lo, hi)})")
        x = float(n)
    if (lo is not None and x < lo) or (hi is not None and x > hi):
        raise ConfigError(f"{where} = {value!r} is out of range (allowed "
                          f"{format_range(kind, lo, hi)})")


def check_start_values(system: SystemDescription, infos: Mapping[str, Any],
                       start_values: Mapping[str, StartValue], origins: Mapping[str, str],
                       configurations: Sequence[tuple[str, Sequence[str]]]) -> None:
    """Check every ``"Component.variable": value`` before any run is built.

    Parameters
    ----------
    system : SystemDescription
        The full system.
    infos : mapping
        :class:`~cosim.engine.schedule.UnitInfo` by component name (kinds and bounds).
    start_values : mapping
        Target to value (scenario values merged with ``--set``).
    origins : mapping
        Target to the text shown for it (``"--set X=Y"``, ``"scenario II"``).
    configurations : sequence of (label, drop)
        The controller configurations that will run; a ``--set`` on an input that a connection
        feeds in any of them is refused (the connection would overwrite it every step).

    Raises
    ------
    ConfigError
        Unknown component or variable, wrong type, non-finite, out of range, or connected.
    """
    fed_in: list[tuple[str, dict[tuple[str, str], str]]] = []
    for label, drop in configurations:
        sub = system.without(drop)
        fed_in.append((label, {(k.end_element, k.end_connector): f"{k.start_element}."
                               f"{k.start_connector}" for k in sub.connections}))
    for target, value in start_values.items():
        origin = origins.get(target, target)
        comp, var = split_target(target, f"{origin}: ")
        try:
            c = system.component(comp)
        except KeyError:
            names = ", ".join(x.name for x in system.components)
            raise ConfigError(f"{origin}: no component {comp!r} (the system has "
                              f"{names})") from None
        info = infos[c.name]
        kind = info.parameters.get(var)
        if kind is None:
            raise ConfigError(f"{origin}: {c.name} has no settable variable {var!r}")
        where = f"{origin}: {c.name}.{var}" if origin != target else f"{c.name}.{var}"
        check_value(kind, info.bounds.get(var, (None, None)), value, where)
        for label, fed in fed_in:
            src = fed.get((c.name, var))
            if src is not None:
                raise ConfigError(f"{origin}: {c.name}.{var} is connected (fed by {src} in the "
                                  f"{label} configuration); only parameters and unconnected "
                                  "inputs can be set")


def check_seed(seed: int, infos: Mapping[str, Any], count: int = 1,
               option: str = "--seed") -> None:
    """Check ``seed .. seed + count - 1`` against every component's ``seed`` variable.

    Raises
    ------
    ConfigError
        If a seed is outside the 32-bit FMI Integer range or the declared bounds.
    """
    last = seed + max(count, 1) - 1
    for name, info in infos.items():
        if info.parameters.get("seed") != "integer":
            continue
        lo, hi = info.bounds.get("seed", (None, None))
        for s, what in ((seed, option), (last, f"{option} + --monte-carlo - 1")):
            check_value("integer", (lo, hi), s, f"{what}: {name}.seed")
    if not INT32_MIN <= seed <= INT32_MAX or not INT32_MIN <= last <= INT32_MAX:
        raise ConfigError(f"{option} {seed}: seeds must fit an FMI Integer (32 bits, "
                          f"[{INT32_MIN}, {INT32_MAX}])")


def check_t_end(t_end: float, step: float) -> None:
    """Check the horizon: finite, > 0, at most :data:`T_END_MAX` (multiples: ``RunSpec``)."""
    if not math.isfinite(t_end) or not 0.0 < t_end <= T_END_MAX:
        raise ConfigError(f"--t-end {t_end!r}: the horizon must be a finite number of seconds in "
                          f"(0, {T_END_MAX:g}] (a multiple of the step {step:g} s)")


#: Most communication steps of one run (``--step``): the time series of a 10^4-s run at 0.01 s.
MAX_STEPS = 1_000_000


def check_step(step: float, default: float, t_end: float, engine: str) -> None:
    """Check ``--step``: finite, > 0, at most :data:`MAX_STEPS` steps over the horizon; for the
    direct engine only the experiment file's step ``default``.

    Whether a unit accepts the step is the unit's to say (a sampled unit takes ``T_s / n``:
    ``hsvl1.sampling``; the master names no model); the FMI engine reports its refusal as the run's
    error. The direct engine calls the core blocks' ``do_step`` with the communication step itself
    and the sampled blocks take only their sample period, the sub-steps being the FMU adapter's.
    """
    if not (math.isfinite(step) and step > 0.0):
        raise ConfigError(f"--step {step!r}: the communication step must be a finite number of "
                          "seconds > 0")
    if t_end / step > MAX_STEPS:
        raise ConfigError(f"--step {step:g}: {t_end:g} s would take {t_end / step:.4g} steps, "
                          f"more than {MAX_STEPS} (shorten --t-end or take a longer step)")
    if engine == "direct" and abs(step - default) > 1e-9 * default:
        raise ConfigError(f"--step {step:g}: the direct engine steps the core blocks by the "
                          f"communication step itself, and the sampled ones take only their "
                          f"sample period ({default:g} s, scenarios.toml [defaults] step); a "
                          "finer step is sub-sampled by the FMU adapter only: use --engine fmi")


def check_unique(items: Sequence[str], option: str) -> None:
    """Refuse a name given twice (``--scenarios I,I`` would run and write the same run twice)."""
    seen: set[str] = set()
    for x in items:
        if x in seen:
            raise ConfigError(f"{option}: {x} is given twice")
        seen.add(x)


def check_output_dir(out: Path) -> None:
    """Check ``--out`` before simulating: :func:`cosim.batch.output_dir.check_out`, the one check of
    the output directory (a directory or absent, not protected, one a batch may replace, writable;
    ``cosim/README.md``, "Output directory"), as a :class:`ConfigError`.

    Raises
    ------
    ConfigError
        If ``out`` is a file, lies below a file, is not a directory a batch owns, or the place is
        not writable.
    """
    from cosim.batch.output_dir import OutputError, check_out

    try:
        check_out(out)
    except OutputError as exc:
        raise ConfigError(str(exc)) from None


def scheduler_endpoint(address: str) -> tuple[str, int]:
    """``(host, port)`` of a ``--scheduler`` address: ``tcp://HOST:PORT``, ``tls://HOST:PORT`` or
    ``HOST:PORT`` (an IPv6 host in brackets: ``tcp://[::1]:8786``).

    Raises
    ------
    ConfigError
        If the address cannot be parsed (empty, unbalanced brackets, no host, a port that is not
        a number in 1..65535, another scheme, a path or query after the port).
    """
    expected = f"--scheduler {address!r}: expected tcp://HOST:PORT (or HOST:PORT)"
    text = address.strip()
    if not text or text != address:
        raise ConfigError(expected)
    text = text if "://" in text else f"tcp://{text}"
    try:
        parts = urlsplit(text)
        host, port = parts.hostname, parts.port
    except ValueError:  # "tcp://[::1" (unbalanced bracket), "tcp://host:notaport", port > 65535
        raise ConfigError(expected) from None
    if (parts.scheme not in ("tcp", "tls") or not host or port is None or not 0 < port < 65536
            or parts.path not in ("", "/") or parts.query or parts.fragment
            or parts.username is not None):
        raise ConfigError(expected)
    return host, port


def check_scheduler(address: str, timeout: float = SCHEDULER_CONNECT_TIMEOUT) -> None:
    """Check that ``--scheduler`` names a dask scheduler: the address parses
    (:func:`scheduler_endpoint`), a TCP connection succeeds, and what answers there speaks dask's
    protocol and says it is a scheduler (dask's handshake and its ``identity`` call), each step
    within ``timeout`` seconds.

    Raises
    ------
    ConfigError
        If the address cannot be parsed, nothing accepts a connection there, or the endpoint is
        not a dask scheduler (silent, another protocol, a dask worker).
    """
    host, port = scheduler_endpoint(address)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        why = exc.strerror or (f"no answer within {timeout:g} s" if isinstance(exc, TimeoutError)
                               else type(exc).__name__)
        raise ConfigError(f"--scheduler {address}: cannot connect to {host}:{port} ({why})") \
            from None
    kind, why = _dask_identity(address if "://" in address else f"tcp://{address}", timeout)
    if kind is None:
        raise ConfigError(f"--scheduler {address}: {host}:{port} is not a dask scheduler ({why})")
    if "Scheduler" not in kind:
        raise ConfigError(f"--scheduler {address}: {host}:{port} is a dask {kind}, not a "
                          "scheduler")


def _dask_identity(url: str, timeout: float) -> tuple[str | None, str]:
    """``(kind, "")`` with what the dask server at ``url`` says it is (``"Scheduler"``,
    ``"Worker"``, ...), or ``(None, why)`` when it gave no dask answer within ``timeout`` s."""
    import asyncio

    from distributed.comm import connect  # lazy: only a run with --scheduler pays for it

    async def ask() -> object:
        comm = await connect(url, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        answer = asyncio.run(asyncio.wait_for(ask(), timeout))
    except TimeoutError:
        return None, f"no dask answer within {timeout:g} s"
    except Exception as exc:  # another protocol: garbage, a closed connection, an HTTP reply ...
        text = " ".join(str(exc).split())
        if "Timed out" in text or isinstance(exc.__cause__, asyncio.TimeoutError | TimeoutError):
            return None, f"no dask handshake within {timeout:g} s"
        return None, ("no dask answer: another protocol or a closed connection "
                      f"({type(exc).__name__})")
    if isinstance(answer, dict) and isinstance(answer.get("type"), str):
        return str(answer["type"]), ""
    return None, "an unexpected answer to dask's identity call"


# -- the system: connections and connector declarations against the units ----------------------

#: FMI 2 causality -> how messages name a variable of it.
_CAUSALITY = {"input": "an input", "output": "an output", "parameter": "a parameter",
              "calculatedParameter": "a calculated parameter", "local": "a local variable",
              "independent": "the independent variable"}
#: Causalities a connection may start at (the master exchanges outputs; a calculated parameter is
#: read once, after initialization, like the vehicle's trim).
_SOURCES = ("output", "calculatedParameter")
_FMI_TYPE = {"real": "Real", "integer": "Integer", "boolean": "Boolean"}


@dataclass(frozen=True)
class Port:
    """A variable of a unit as a connection sees it.

    Attributes
    ----------
    causality : str
        FMI 2 causality (``input``, ``output``, ``parameter``, ``calculatedParameter``, ``local``,
        ``independent``).
    type : str
        FMI 2 type (``Real``, ``Integer``, ``Boolean``, ``String``, ``Enumeration``).
    """

    causality: str
    type: str


def fmu_ports(model_description: Any) -> dict[str, Port]:
    """The :class:`Port` of every variable of an FMU (an fmpy ``ModelDescription``)."""
    return {v.name: Port(v.causality, v.type) for v in model_description.modelVariables}


def block_ports(block: type) -> dict[str, Port]:
    """The :class:`Port` of every variable a core block declares (``hsvl1.block.Variable``: its
    ``INPUTS``, ``OUTPUTS``, ``PARAMETERS`` and ``CALCULATED``), as its FMU would have them."""
    ports: dict[str, Port] = {}
    for attr, causality in (("INPUTS", "input"), ("OUTPUTS", "output"),
                            ("PARAMETERS", "parameter"), ("CALCULATED", "calculatedParameter")):
        for v in getattr(block, attr, ()):
            ports[v.name] = Port(causality, _FMI_TYPE.get(getattr(v, "kind", "real"), "Real"))
    return ports


def _connection_problem(start: str, a: Port | None, end: str, b: Port | None) -> str | None:
    """Why a connection ``start -> end`` between ports ``a`` and ``b`` cannot be made (``None``:
    it can). ``start``/``end`` are ``Component.variable``."""
    for name, port in ((start, a), (end, b)):
        if port is None:
            comp, _, var = name.partition(".")
            return f"{comp} has no variable {var}"
    assert a is not None and b is not None
    if a.causality not in _SOURCES:
        return (f"{start} is {_CAUSALITY.get(a.causality, a.causality)}; a connection starts at "
                "an output or a calculated parameter")
    if b.causality == "parameter" and a.causality != "calculatedParameter":
        return (f"{end} is a parameter, set once at initialization: it can be fed by a calculated "
                f"parameter, not by the output {start}")
    if b.causality not in ("input", "parameter"):
        return (f"{end} is {_CAUSALITY.get(b.causality, b.causality)}; a connection ends at an "
                "input, or (from a calculated parameter) at a parameter")
    if a.type != b.type:
        return f"{start} is {a.type} but {end} is {b.type}"
    if a.type != "Real":
        return f"{start} and {end} are {a.type}: the master exchanges Real values only"
    return None


def check_connections(system: SystemDescription,
                      ports: Mapping[str, Mapping[str, Port]]) -> None:
    """Check every connection of ``system`` against its units' variables.

    A connection starts at an output or a calculated parameter and ends at an input; a parameter
    may be fed by a calculated parameter (both are fixed after initialization, the master sets it
    in initialization mode). Both ends are Real (the signal vector of :mod:`cosim.engine.schedule`).

    Parameters
    ----------
    system : SystemDescription
        The full system (every configuration runs a part of it).
    ports : mapping
        Component name to its :class:`Port` by variable name (:func:`fmu_ports` for the FMI
        engine, :func:`block_ports` for the direct engine).

    Raises
    ------
    SSPError
        One line: the SSP, the connection and what is wrong with it.
    """
    for k in system.connections:
        for comp in (k.start_element, k.end_element):
            if comp not in ports:
                raise SSPError(f"{system.origin}: connection {k}: no component {comp!r}")
        start = f"{k.start_element}.{k.start_connector}"
        end = f"{k.end_element}.{k.end_connector}"
        why = _connection_problem(start, ports[k.start_element].get(k.start_connector),
                                  end, ports[k.end_element].get(k.end_connector))
        if why:
            raise SSPError(f"{system.origin}: connection {k}: {why}")


def check_connectors(system: SystemDescription,
                     ports: Mapping[str, Mapping[str, Port]]) -> None:
    """Check the SSD's connector declarations against the units: every declared connector exists,
    its ``kind`` is the variable's causality (or ``unspecified``), its type element (``ssc:Real``,
    ...) the variable's type.

    Raises
    ------
    SSPError
        One line: the SSP, the component, the connector and what disagrees.
    """
    for c in system.components:
        unit = ports.get(c.name, {})
        for name, kind in c.connectors.items():
            where = f"{system.origin}: component {c.name}: connector {name}"
            port = unit.get(name)
            if port is None:
                raise SSPError(f"{where} is declared but {c.name} has no variable {name}")
            if kind not in (port.causality, "unspecified"):
                raise SSPError(f"{where} is declared {kind} but {c.name}.{name} is "
                               f"{_CAUSALITY.get(port.causality, port.causality)}")
            declared = c.connector_types.get(name)
            if declared is not None and declared != port.type:
                raise SSPError(f"{where} is declared {declared} but {c.name}.{name} is "
                               f"{port.type}")


def check_system(system: SystemDescription, ports: Mapping[str, Mapping[str, Port]]) -> None:
    """:func:`check_connections`, then :func:`check_connectors` (the first problem is raised)."""
    check_connections(system, ports)
    check_connectors(system, ports)


# -- the arguments of cosim.study.api.plan (what the command line passes, and Python callers) --
#
# Messages name an argument by its command-line spelling (``t_end`` as ``--t-end``, an override as
# ``--set C.v=X``), so that a refused value reads the same from the API and from cosim/run.py.

def _type_name(value: object) -> str:
    return type(value).__name__


def _is_bool(value: object) -> bool:
    return isinstance(value, bool | np.bool_)


def as_names(value: object, option: str) -> list[str] | None:
    """``None`` (all), one name (a ``str``) or a sequence of names, as a list.

    Raises
    ------
    ConfigError
        If ``value`` is not a name or a sequence of names.
    """
    if value is None:
        return None
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, Sequence) or isinstance(items, bytes | bytearray):
        raise ConfigError(f"{option} {value!r}: expected a name or a list of names, not "
                          f"{_type_name(value)}")
    for x in items:
        if not isinstance(x, str) or not x.strip():
            raise ConfigError(f"{option}: {x!r} is not a name (a non-empty str)")
    if not items:
        raise ConfigError(f"{option} is empty")
    return [x.strip() for x in items]


def as_real(value: object, option: str, what: str) -> float:
    """A Python real number (``int``/``float``, not ``bool``) as a float; finiteness and range are
    the caller's checks.

    Raises
    ------
    ConfigError
        For a ``bool``, a ``str``, a complex number or anything else that is not a real number.
    """
    return float(_number(value, numbers.Real, option, f"{what} must be a number"))


def as_integer(value: object, option: str, what: str) -> int:
    """A Python integer (``int``, not ``bool`` or ``float``).

    Raises
    ------
    ConfigError
        For anything that is not an integer.
    """
    return int(_number(value, numbers.Integral, option, f"{what} must be an integer"))


def _number(value: object, kind: type, option: str, must: str) -> Any:
    """``value`` if it is a ``kind`` and not a Boolean, else the :class:`ConfigError` ``must``."""
    if _is_bool(value) or not isinstance(value, kind):
        raise ConfigError(f"{option} {value!r}: {must}, not {_type_name(value)}")
    return value


#: Upper bounds of the count options (cosim/README.md, "Validation"), checked before anything is
#: planned: a larger value would only exhaust memory or processes, never finish.
#: ``--monte-carlo``: seeds per random scenario (a 50-seed campaign is the committed one).
MAX_MONTE_CARLO = 10_000
#: ``--workers``: local worker processes (each holds its own FMU instances, about 100 MB).
MAX_WORKERS = 256
#: ``--arity`` of ``--envelope``: delays tried per cell and search level.
MAX_ARITY = 64
#: ``--map-seeds`` of ``--envelope``: seeds per random cell of a severity map.
MAX_MAP_SEEDS = 1_000


def check_count(value: int | None, option: str, upper: int) -> None:
    """Check a count option: ``None`` (not given) or ``1 <= value <= upper``.

    Raises
    ------
    ConfigError
        One line naming the option, the bound and the value.
    """
    if value is None:
        return
    if value < 1:
        raise ConfigError(f"{option} must be >= 1, got {value}")
    if value > upper:
        raise ConfigError(f"{option} must be <= {upper}, got {value}")


def as_choice(value: object, choices: Sequence[str], option: str) -> str:
    """``value`` if it is one of ``choices``.

    Raises
    ------
    ConfigError
        Otherwise, listing the choices.
    """
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(f"{option} {value!r} is not one of {', '.join(choices)}")
    return value


def as_path(value: object, option: str) -> Path:
    """A ``str`` or ``os.PathLike`` as a :class:`~pathlib.Path`.

    Raises
    ------
    ConfigError
        For anything else (or an empty string).
    """
    if isinstance(value, os.PathLike) or (isinstance(value, str) and value.strip()):
        return Path(value)
    raise ConfigError(f"{option} {value!r}: expected a path (str or os.PathLike), not "
                      f"{_type_name(value)}")


def value_text(value: StartValue) -> str:
    """A start value as it is written after ``--set C.v=`` (``true``, ``5``, ``0.05``, ``nan``)."""
    if _is_bool(value):
        return "true" if value else "false"
    return repr(int(value)) if isinstance(value, numbers.Integral) else repr(float(value))


def as_start_value(target: str, value: object,
                   parse: Callable[[str], StartValue]) -> tuple[StartValue, str]:
    """One override: ``(value, origin)``, where ``origin`` (``--set C.v=X``) names it in messages.

    A ``bool``, an integer or a real number is taken as it is (numpy scalars as the Python
    value); a ``str`` is read as the text of ``--set C.v=TEXT`` (``parse``, i.e.
    :func:`cosim.engine.schedule.parse_value`: ``"6"``, ``"0.05"``, ``"true"``). Whether the value
    fits the variable is :func:`check_start_values`'s.

    Raises
    ------
    ConfigError
        For a target that is not ``Component.variable`` or a value of another type (``None``,
        a complex number, a list, ...).
    """
    if not isinstance(target, str):
        raise ConfigError(f"--set {target!r}: the target must be a str 'Component.variable', "
                          f"not {_type_name(target)}")
    if isinstance(value, str):
        try:
            parsed = parse(value)
        except ConfigError as exc:
            raise ConfigError(f"--set {target}={value.strip()}: {exc}") from None
    elif _is_bool(value):
        parsed = bool(value)
    elif isinstance(value, numbers.Integral):
        parsed = int(value)
    elif isinstance(value, numbers.Real):
        parsed = float(value)
    else:
        raise ConfigError(f"--set {target}={value!r}: value {value!r} is not a number or "
                          f"true/false ({_type_name(value)})")
    origin = f"--set {target}={value.strip() if isinstance(value, str) else value_text(parsed)}"
    split_target(target, f"{origin}: ")
    return parsed, origin


def as_start_values(overrides: object, parse: Callable[[str], StartValue]
                    ) -> tuple[dict[str, StartValue], dict[str, str]]:
    """Every override through :func:`as_start_value`: ``(values, origins)`` by target.

    Raises
    ------
    ConfigError
        If ``overrides`` is not a mapping, or for its first bad entry.
    """
    if overrides is None:
        return {}, {}
    if not isinstance(overrides, Mapping):
        raise ConfigError(f"--set: overrides must be a mapping {{'Component.variable': value}}, "
                          f"not {_type_name(overrides)}")
    values, origins = {}, {}
    for target, value in overrides.items():
        values[target], origins[target] = as_start_value(target, value, parse)
    return values, origins


def check_not_dropped(system: SystemDescription, overrides: Mapping[str, StartValue],
                      origins: Mapping[str, str],
                      configurations: Sequence[tuple[str, Sequence[str]]]) -> None:
    """Refuse an override of a component that every selected configuration drops: it would
    change nothing (the baseline configuration has no L1 units). With a matrix, an override of a
    component that some configurations keep applies to those.

    Raises
    ------
    ConfigError
        Naming the override, the component and the configurations.
    """
    for target in overrides:
        comp = target.partition(".")[0]
        if not system.has_component(comp):
            continue  # check_start_values names it
        if any(system.without(drop).has_component(comp) for _label, drop in configurations):
            continue
        labels = [label for label, _drop in configurations]
        which = (f"the {labels[0]} configuration" if len(labels) == 1 else
                 f"any of the configurations {', '.join(labels)}")
        raise ConfigError(f"{origins.get(target, target)}: {system.component(comp).name} is not "
                          f"part of {which} (dropped), so the value would change nothing")

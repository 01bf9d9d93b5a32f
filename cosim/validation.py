"""Checks made before anything is simulated (issue 10, item 2; cosim/README.md "Validation").

Every command-line value and every start value (``--set`` and the scenarios' own) is checked up
front, against the model descriptions of the FMUs in the SSP (``min``/``max``, type, settable or
connected) or, for ``--engine direct``, against the same declarations of the core blocks
(``hsvl1.block.Variable``). A refused value raises :class:`~cosim.runtypes.ConfigError` with one
line naming the component, the variable, the value and the allowed range; ``cosim/run.py`` turns
it into exit status 2.

FMI 2 ``min``/``max`` are inclusive. A bound "> 0" on a Real is declared as the smallest positive
normal double (``hsvl1.block.POSITIVE``), "< 0" as its negative and "< 1" as the largest double
below 1 (``hsvl1.block.BELOW_ONE``); messages print them as ``> 0``, ``< 0``, ``1)``.
"""

from __future__ import annotations

import math
import shutil
import socket
import sys
import tempfile
from pathlib import Path
from typing import Any, Mapping, Sequence
from urllib.parse import urlsplit

from cosim.runtypes import ConfigError, StartValue
from cosim.sigdefer import deferred_sigint
from cosim.ssp import SystemDescription

#: Range of an FMI 2 Integer (a C ``int``).
INT32_MIN, INT32_MAX = -2**31, 2**31 - 1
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
        :class:`~cosim.schedule.UnitInfo` by component name (kinds and bounds).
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
        comp, dot, var = target.partition(".")
        if not dot or not comp or not var:
            raise ConfigError(f"{origin}: target {target!r} is not Component.variable")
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


def check_unique(items: Sequence[str], option: str) -> None:
    """Refuse a name given twice (``--scenarios I,I`` would run and write the same run twice)."""
    seen: set[str] = set()
    for x in items:
        if x in seen:
            raise ConfigError(f"{option}: {x} is given twice")
        seen.add(x)


def check_output_dir(out: Path) -> None:
    """Check that ``--out`` is (or can become) a writable directory, before simulating.

    The directory itself and the one that holds it (where a batch may stage its files) are probed
    by creating and removing a temporary directory, which also catches read-only file systems.

    Raises
    ------
    ConfigError
        If ``out`` is a file, lies below a file, or the place is not writable.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is a file, not a directory")
    probe = out if out.is_dir() else out.parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"--out {out}: {probe} is a file, not a directory")
    for d in dict.fromkeys((probe, out.parent if out.is_dir() and out.parent.exists() else probe)):
        with deferred_sigint() as sig:  # a stop signal in between would leave the probe behind
            try:
                tmp = tempfile.mkdtemp(prefix=".hsvl1-probe-", dir=d)
            except OSError as exc:
                raise ConfigError(f"--out {out}: cannot write in {d} "
                                  f"({exc.strerror or type(exc).__name__})") from None
            shutil.rmtree(tmp, ignore_errors=True)
        sig.raise_received()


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

    async def bounded() -> object:
        return await asyncio.wait_for(ask(), timeout)

    try:
        answer = asyncio.run(bounded())
    except (asyncio.TimeoutError, TimeoutError):
        return None, f"no dask answer within {timeout:g} s"
    except Exception as exc:  # another protocol: garbage, a closed connection, an HTTP reply ...
        text = " ".join(str(exc).split())
        if "Timed out" in text or isinstance(exc.__cause__, (asyncio.TimeoutError, TimeoutError)):
            return None, f"no dask handshake within {timeout:g} s"
        return None, ("no dask answer: another protocol or a closed connection "
                      f"({type(exc).__name__})")
    if isinstance(answer, dict) and isinstance(answer.get("type"), str):
        return str(answer["type"]), ""
    return None, "an unexpected answer to dask's identity call"

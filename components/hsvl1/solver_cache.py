"""Stored results of the solvers a unit calls at initialization (start-up time, docs/benchmarks.md).

A unit's initialization solves the same problems on the same data in every run: the baseline's
pole placement (:func:`scipy.signal.place_poles`, eq. 10), the exact zero-order holds of the
command filters and of the L1 loops (:func:`scipy.linalg.expm`, eqs. 17-21 and 22-25) and the
vehicle's trim (:func:`scipy.optimize.root`; docs/spec.md, section 2). Importing
:mod:`scipy.signal`,
:mod:`scipy.linalg` and :mod:`scipy.optimize` costs about 0.6 s, a quarter of a whole
``cosim/run.py`` run, for answers that do not change. This module keeps those answers in
``data/solver_cache.toml``, each keyed by the SHA-256 of the exact problem *and* of the software
that solved it:

* ``place_poles``: the bytes of ``A``, ``B`` and the requested poles;
* ``expm``: the bytes of the matrix;
* ``trim``: ``V, h, gamma``, every coefficient in force, the start guess and the trim residual at
  the start guess (a fingerprint of the model equations, so an edited model misses the cache);

each with the scipy and numpy versions. A hit returns the stored floats (``float.hex``), bit for
bit what the solver returned; anything else (another problem, other versions, a missing,
unreadable or malformed file) calls the solver itself, importing scipy only then. So the cache can
make a run faster, never different; a trim read from it is still checked against the trim
tolerance on the current model (:func:`hsvl1.trim.solve_trim`).

scipy is never imported for the key: its version is read from its installed metadata
(:func:`installed_versions`). A host without scipy (only numpy is needed at run time,
docs/hosts.md) keys the problems with the versions the file was written with (its ``[solver]``
table), so it uses exactly the answers a host with those versions computes; a problem the file does
not hold then needs scipy, and its absence is one sentence naming it
(:func:`hsvl1.host.import_solver`).

What it buys, measured (``benchmarks/infra_ab.py``, ``solver-cache``, which makes every unit's
copy of this module find the file unreadable): the whole process ``cosim/run.py --scenarios I
--controllers augmented --t-end 5 --no-plots`` took 0.62 s against 1.39 s solving at every start
(wall, median of 11 interleaved pairs, ratio 0.45; CPU 0.68 s against 1.60 s, ratio 0.43; on the
machine under heavy load 4.75 s against 11.03 s, ratio 0.43). Nothing simpler buys it: the time is
scipy's import and the solvers themselves, which only a stored answer avoids; the key makes a
stale answer impossible to use.

Regenerate after a change of the design data, of the model, of a solver call, or of scipy or
numpy (``tests/cosim/test_solver_cache_update.py`` fails when a committed run's initialization
misses the cache)::

    python -m cosim.study.solver_cache_update
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import struct
import tomllib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .host import import_solver

CACHE_FILE = Path(__file__).resolve().parent / "data" / "solver_cache.toml"
#: The problem kinds, each a table of the file.
KINDS = ("place_poles", "expm", "trim")

#: Table of the file holding the versions that computed its entries: ``[solver] versions = ...``.
VERSIONS_TABLE = "solver"

_loaded: dict[Path, dict[str, dict[str, np.ndarray]]] = {}
_loaded_versions: dict[Path, str | None] = {}
_recording: list[dict[str, dict[str, np.ndarray]]] = []
_fresh: list[bool] = []
#: this Python's versions, encoded (None: no scipy), once per process
_versions_text: list[bytes | None] = []


def installed_versions() -> str | None:
    """``"scipy X numpy Y"`` of this Python, without importing scipy (its installed metadata);
    ``None`` when scipy is not installed."""
    if not _versions_text:
        if importlib.util.find_spec("scipy") is None:
            _versions_text.append(None)
        else:
            try:
                scipy_version = importlib.metadata.version("scipy")
            except importlib.metadata.PackageNotFoundError:  # importable without metadata
                import scipy

                scipy_version = scipy.__version__
            _versions_text.append(f"scipy {scipy_version} numpy {np.__version__}".encode())
    own = _versions_text[0]
    return None if own is None else own.decode()


def _versions(path: Path | None) -> bytes:
    """The versions a key is made with: this Python's, or without scipy those the file ``path``
    was written with (an empty string when it records none: then no key matches)."""
    own = installed_versions()
    if own is None:
        read(path)
        own = _loaded_versions.get(CACHE_FILE if path is None else Path(path)) or ""
    return own.encode()


def problem_key(kind: str, arrays: Sequence[np.ndarray], extra: Sequence[float] = (),
                path: Path | None = None) -> str:
    """SHA-256 (hex) of one problem: its kind, the shapes and bytes of ``arrays``, the floats
    ``extra`` and the scipy/numpy versions (:func:`_versions`, of the file ``path`` without
    scipy)."""
    h = hashlib.sha256(kind.encode())
    for arr in arrays:
        a = np.ascontiguousarray(arr)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    h.update(struct.pack(f"<{len(extra)}d", *extra))
    h.update(_versions(path))
    return h.hexdigest()


def _parse(raw: dict) -> dict[str, dict[str, np.ndarray]]:
    out: dict[str, dict[str, np.ndarray]] = {}
    for kind in KINDS:
        table = raw.get(kind, {})
        if not isinstance(table, dict):
            raise ValueError(kind)
        out[kind] = {key: np.array([[float.fromhex(x) for x in row] for row in entry["value"]])
                     for key, entry in table.items()}
    return out


def read(path: Path | None = None) -> dict[str, dict[str, np.ndarray]]:
    """``{kind: {key: value}}`` of a cache file (values 2-D float arrays); empty tables if the
    file is missing, unreadable or malformed (``path``: default :data:`CACHE_FILE`). Read once
    per path and process."""
    path = CACHE_FILE if path is None else Path(path)
    if path not in _loaded:
        try:
            with open(path, "rb") as f:
                raw = tomllib.load(f)
            _loaded[path] = _parse(raw)
            versions = raw.get(VERSIONS_TABLE, {}).get("versions")
            _loaded_versions[path] = versions if isinstance(versions, str) else None
        except (OSError, tomllib.TOMLDecodeError, KeyError, TypeError, ValueError,
                AttributeError):
            _loaded[path] = {kind: {} for kind in KINDS}
            _loaded_versions[path] = None
    return _loaded[path]


def forget() -> None:
    """Drop what :func:`read` has read (after the file was rewritten)."""
    _loaded.clear()
    _loaded_versions.clear()


def cached(kind: str, key: str, shape: tuple[int, int], solve: Callable[[], np.ndarray],
           path: Path | None = None,
           accept: Callable[[np.ndarray], bool] | None = None) -> np.ndarray:
    """The stored value of ``(kind, key)`` if it has ``shape`` (and ``accept(value)`` holds,
    when given), else ``solve()``.

    While :func:`recording` is active the value returned is also recorded under its key; while
    a ``fresh`` recording is active, stored values are not used (every value is solved).
    """
    hit = None if any(_fresh) else read(path)[kind].get(key)
    if hit is not None and hit.shape == shape and (accept is None or accept(hit)):
        value = hit.copy()
    else:
        value = np.asarray(solve())
    for record in _recording:
        record[kind][key] = np.array(value, dtype=float).reshape(shape)
    return value


def expm(M: np.ndarray, path: Path | None = None) -> np.ndarray:
    """``scipy.linalg.expm(M)`` of a square float matrix, from the cache when stored."""
    M = np.asarray(M, dtype=float)

    def solve() -> np.ndarray:
        linalg = import_solver("scipy.linalg", f"The {M.shape[0]}x{M.shape[1]} matrix "
                               "exponential (a discretization)")
        return linalg.expm(M)

    return cached("expm", problem_key("expm", [M], path=path), M.shape, solve, path)


def place(A: np.ndarray, B: np.ndarray, poles: Sequence[complex],
          path: Path | None = None) -> np.ndarray:
    """``scipy.signal.place_poles(A, B, poles).gain_matrix`` (eq. 10), from the cache when
    stored."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    P = np.asarray(poles)  # as given: real poles take another path in place_poles than complex

    def solve() -> np.ndarray:
        signal = import_solver("scipy.signal", f"The pole placement at the poles {P.tolist()}")
        return signal.place_poles(A, B, P).gain_matrix

    return cached("place_poles", problem_key("place_poles", [A, B, P], path=path),
                  (B.shape[1], A.shape[0]), solve, path)


@contextmanager
def recording(fresh: bool = False) -> Iterator[dict[str, dict[str, np.ndarray]]]:
    """Record every value the solvers return while the block runs; yields the
    ``{kind: {key: value}}`` collected, for :func:`write`.

    Parameters
    ----------
    fresh : bool
        Solve every problem, ignoring stored values (what a rewrite of the file needs).
    """
    record: dict[str, dict[str, np.ndarray]] = {kind: {} for kind in KINDS}
    _recording.append(record)
    _fresh.append(bool(fresh))
    try:
        yield record
    finally:
        _recording.remove(record)
        _fresh.pop()


def write(entries: dict[str, dict[str, np.ndarray]], path: Path | None = None) -> Path:
    """Write ``entries`` (``{kind: {key: 2-D array}}``) as the whole cache file ``path``
    (default :data:`CACHE_FILE`), with the versions of this Python (which computed them) in its
    ``[solver]`` table."""
    versions = installed_versions()
    if versions is None:
        raise RuntimeError("writing the solver cache needs scipy (the versions that computed it)")
    lines = ["# Solver results (float.hex) keyed by SHA-256 of the problem and the scipy/numpy",
             "# versions; written by `python -m cosim.study.solver_cache_update` "
             "(hsvl1/solver_cache.py).",
             "# A key that does not match is simply not used. [solver] versions: the versions",
             "# that computed the entries (the keys of a host without scipy).", "",
             f"[{VERSIONS_TABLE}]", f'versions = "{versions}"', ""]
    for kind in KINDS:
        for key in sorted(entries.get(kind, {})):
            rows = ", ".join("[" + ", ".join(f'"{float(x).hex()}"' for x in row) + "]"
                             for row in np.atleast_2d(entries[kind][key]))
            lines += [f"[{kind}.{key}]", f"value = [{rows}]", ""]
    path = CACHE_FILE if path is None else Path(path)
    path.write_text("\n".join(lines))
    _loaded.pop(path, None)
    _loaded_versions.pop(path, None)
    return path

"""Cached results of :func:`scipy.signal.place_poles` for the baseline design (eq. 10; issue 14).

Importing :mod:`scipy.signal` costs about 0.4 s, a sixth of a whole ``cosim/run.py`` run, and the
baseline controller needs it only for one pole placement on constant data at import. This module
keeps the gain of each placement problem met so far in ``data/place_poles_cache.toml``, keyed by
the exact problem *and* the software that solved it: the SHA-256 of the bytes of ``A``, ``B``,
the requested poles and the scipy and numpy versions. A hit returns the stored gain, bit for bit
what ``place_poles`` returned (stored as ``float.hex``); anything else (another problem, another
scipy or numpy, a missing or unreadable file) falls back to ``place_poles`` itself. So the cache
can make a run faster, never different.

Regenerate (after a change of the design data, of scipy or numpy; ``tests/core/test_baseline.py``
fails when the nominal design misses the cache)::

    python -m hsvl1.gain_cache
"""

from __future__ import annotations

import hashlib
import sys
import tomllib
from pathlib import Path
from typing import Sequence

import numpy as np

CACHE_FILE = Path(__file__).resolve().parent / "data" / "place_poles_cache.toml"


def _versions() -> bytes:
    import scipy

    return f"scipy {scipy.__version__} numpy {np.__version__}".encode()


def problem_key(A: np.ndarray, B: np.ndarray, poles: Sequence[complex]) -> str:
    """SHA-256 (hex) of the placement problem and of the scipy/numpy versions solving it."""
    h = hashlib.sha256()
    for arr in (np.ascontiguousarray(A, dtype=float), np.ascontiguousarray(B, dtype=float),
                np.ascontiguousarray(np.asarray(poles, dtype=complex))):
        h.update(str(arr.shape).encode())
        h.update(arr.tobytes())
    h.update(_versions())
    return h.hexdigest()


def _read(path: Path) -> dict[str, np.ndarray]:
    """``{key: gain}`` of the cache file; empty if it is missing or unreadable."""
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
        return {k: np.array([[float.fromhex(x) for x in row] for row in v["K"]])
                for k, v in raw.get("gain", {}).items()}
    except (OSError, tomllib.TOMLDecodeError, KeyError, TypeError, ValueError, AttributeError):
        return {}


def place(A: np.ndarray, B: np.ndarray, poles: Sequence[complex],
          path: Path = CACHE_FILE) -> np.ndarray:
    """``place_poles(A, B, poles).gain_matrix``, from the cache when it holds this problem for
    the installed scipy and numpy, else computed (:mod:`scipy.signal` imported only then)."""
    hit = _read(path).get(problem_key(A, B, poles))
    if hit is not None and hit.shape == (np.shape(B)[1], np.shape(A)[0]):
        return hit
    return compute(A, B, poles)


def compute(A: np.ndarray, B: np.ndarray, poles: Sequence[complex]) -> np.ndarray:
    """``scipy.signal.place_poles(A, B, poles).gain_matrix`` (eq. 10), no cache."""
    from scipy.signal import place_poles

    return place_poles(A, B, np.asarray(poles)).gain_matrix


def write(problems: Sequence[tuple[np.ndarray, np.ndarray, Sequence[complex]]],
          path: Path = CACHE_FILE) -> Path:
    """Solve ``problems`` with :func:`compute` and write them (with the entries already in the
    file for other keys) to ``path``."""
    entries = _read(path)
    for A, B, poles in problems:
        entries[problem_key(A, B, poles)] = compute(A, B, poles)
    lines = ["# scipy.signal.place_poles gains (float.hex), keyed by SHA-256 of (A, B, poles,",
             "# scipy and numpy versions); written by `python -m hsvl1.gain_cache`",
             "# (hsvl1/gain_cache.py). A key that does not match is simply not used.", ""]
    for key in sorted(entries):
        rows = ", ".join("[" + ", ".join(f'"{float(x).hex()}"' for x in row) + "]"
                         for row in entries[key])
        lines += [f'[gain.{key}]', f"K = [{rows}]", ""]
    path.write_text("\n".join(lines))
    return path


def main() -> int:
    """Write the nominal baseline design's placement into :data:`CACHE_FILE`."""
    from .baseline import design_problem

    print(write([design_problem()]))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Run ``cosim/run.py`` with one piece of the master's infrastructure swapped for the simpler way.

Usage (from the repository root)::

    python benchmarks/infra_variants.py VARIANT cosim/run.py [ARGS ...]

``VARIANT`` is one of :data:`VARIANTS` (``default`` changes nothing). Each variant replaces one
hand-written piece by the standard way it has to beat, in this process only (and its forked run
children), then runs ``cosim/run.py`` as ``__main__``; ``benchmarks/infra_ab.py`` times such
processes A/B-interleaved. What a variant does is beside it in :data:`VARIANTS`.
"""

from __future__ import annotations

import contextlib
import os
import runpy
import sys
import tempfile
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any


def replace(module: Any, name: str, value: Any) -> None:
    """Set ``module.name`` to ``value``; raises if the module has no such attribute (a variant
    that replaced nothing would time the project against itself)."""
    if not hasattr(module, name):
        raise AttributeError(f"{module.__name__} has no {name}: the variant is out of date")
    setattr(module, name, value)


def _default() -> None:
    """Nothing replaced."""


def _fmpy_extract() -> None:
    """The unpack cache (:mod:`cosim.system.unpack_cache`) replaced by ``fmpy.extract`` of every
    archive (the SSP, then each FMU) into a fresh temporary directory of this process (removed at
    exit); the archive checks (regular file, limits, nested FMUs) are still made first."""
    import fmpy

    from cosim.engine import fmi
    from cosim.system import ssp
    from cosim.system.archives import Archive

    def unpacked(archive: Path, prefix: str, fallback: Callable[[], Path],
                 label: str | None = None, check: Callable[[Archive], None] | None = None
                 ) -> Path:
        with Archive(archive, label) as arc:
            if check is not None:
                check(arc)
        target = fallback()
        fmpy.extract(str(archive), str(target))
        return target

    replace(ssp, "unpacked", unpacked)
    replace(fmi, "unpacked", unpacked)


def _no_solver_cache() -> None:
    """The solver cache (``components/hsvl1/solver_cache.py``) not read: every unit's copy of
    ``hsvl1`` (each FMU bundles its own, all in this process) finds ``data/solver_cache.toml``
    unreadable, so every pole placement, ``expm`` and trim is solved (scipy imported)."""
    load = tomllib.load

    def refusing_load(f: Any, **kw: Any) -> dict[str, Any]:
        if str(getattr(f, "name", "")).endswith("solver_cache.toml"):
            raise tomllib.TOMLDecodeError("benchmark: solver cache off")
        return load(f, **kw)

    replace(tomllib, "load", refusing_load)


def _tempdir_scratch() -> None:
    """:class:`cosim.common.scratch.ScratchRoot` replaced by a ``tempfile.TemporaryDirectory``
    that ``TMPDIR`` points at while the batch runs (no stale-root sweep, no held signals)."""
    from cosim.common import scratch as scratch_module

    @contextlib.contextmanager
    def scratch() -> Iterator[str]:
        old = os.environ.get("TMPDIR")
        with tempfile.TemporaryDirectory(prefix="hsvl1-batch-") as d:
            os.environ["TMPDIR"] = tempfile.tempdir = d
            try:
                yield d
            finally:
                tempfile.tempdir = None
                if old is None:
                    os.environ.pop("TMPDIR", None)
                else:
                    os.environ["TMPDIR"] = old

    replace(scratch_module, "ScratchRoot", scratch)


def _two_renames() -> None:
    """The ``renameat2`` exchange of :mod:`cosim.batch.output_dir` off: the commit renames the old
    ``--out`` aside and the staging directory into place (its fallback)."""
    from cosim.batch import output_dir

    replace(output_dir, "_exchange", lambda a, b: False)


#: Variant name -> what it does (the function's docstring says what).
VARIANTS: dict[str, Callable[[], None]] = {
    "default": _default,
    "fmpy-extract": _fmpy_extract,
    "no-solver-cache": _no_solver_cache,
    "tempdir-scratch": _tempdir_scratch,
    "two-renames": _two_renames,
}


def main(argv: list[str]) -> None:
    """Apply ``argv[0]``'s variant, then run the script ``argv[1]`` with the rest as arguments."""
    variant, script, *rest = argv
    VARIANTS[variant]()
    sys.argv = [script, *rest]
    runpy.run_path(script, run_name="__main__")


if __name__ == "__main__":
    main(sys.argv[1:])

"""Plain file output shared by every layer: atomic writes, CSV text, JSON-ready values."""

from __future__ import annotations

import csv
import io
import os
import platform
import secrets
import sys
from collections.abc import Iterable, Mapping, Sequence
from contextlib import suppress
from importlib import metadata as _md
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["atomic_write", "csv_text", "jsonable", "tool_versions"]


def _create_temp(path: Path) -> tuple[int, str]:
    """Create ``.<name>.<8 random characters>.tmp`` beside ``path`` with the usual file mode
    (``0666`` less the process umask, applied by the kernel: ``mkstemp`` would make it ``0600``,
    and reading the umask means setting it, for every thread of the process)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _attempt in range(100):
        tmp = str(path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {path}")


def atomic_write(path: str | os.PathLike[str], data: str | bytes) -> Path:
    """Write ``data`` to ``path`` atomically (parent directories are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _create_temp(path)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def csv_text(rows: Iterable[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """A table as CSV text: header ``columns``, one line per row (``\n`` line ends)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def tool_versions() -> dict[str, str]:
    """Versions of Python and the packages the master depends on."""
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for pkg in ("numpy", "scipy", "fmpy", "pythonfmu", "dask", "distributed", "matplotlib",
                "hypersonic-l1-cosim"):
        try:
            out[pkg] = _md.version(pkg)
        except _md.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def jsonable(x: Any) -> Any:
    """``x`` with mappings, sequences and numpy scalars turned into plain JSON values."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.floating | np.integer | np.bool_):
        return x.item()
    return x

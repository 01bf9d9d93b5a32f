"""Where a batch writes when no ``--out`` is given (``cosim/README.md``, "Output directory").

The committed reproduction ``results/`` is written only when it is named (``make run`` passes
``--out results``): a batch without ``--out`` goes to a fresh directory
``./hsvl1-runs/<YYYYmmdd-HHMMSS>`` of the working directory (with ``-2``, ``-3``, ... when two
batches start in the same second), so that trying a gain with ``--set`` never replaces the paper's
reproduction. The directory does not exist yet when it is chosen; the output model
(:mod:`cosim.batch.output_dir`) then creates it, and refuses, as for any ``--out``, a non-empty
directory that no batch of this project wrote.
"""

from __future__ import annotations

import time
from pathlib import Path

#: The parent of the directories chosen by :func:`fresh_out_dir`, relative to the working
#: directory.
RUNS_ROOT = Path("hsvl1-runs")
#: What ``--help`` says about the default of ``--out``.
OUT_HELP = (f"output directory (default: a new {RUNS_ROOT}/<date-time>/ here; `--out results` "
            "replaces the committed reproduction)")


def fresh_out_dir(root: Path = RUNS_ROOT, now: float | None = None) -> Path:
    """A path under ``root`` that does not exist yet, named after the local time ``now``.

    ``root`` is created (a batch stages its files beside ``OUT``, so the parent must exist); the
    directory itself is left for the batch to create.

    Parameters
    ----------
    root : Path
        The parent (default :data:`RUNS_ROOT`).
    now : float, optional
        Seconds since the epoch (default: now).

    Returns
    -------
    Path
        ``root/YYYYmmdd-HHMMSS``, or ``root/YYYYmmdd-HHMMSS-N`` for the first free ``N >= 2``.
    """
    root.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    candidate = root / stamp
    n = 2
    while candidate.exists():
        candidate = root / f"{stamp}-{n}"
        n += 1
    return candidate

"""Command-line pieces shared by the master's commands (``cosim/run.py`` and its ``--envelope``).

One-line usage errors with exit status 2 (``cosim/README.md``, "Exit codes") instead of
argparse's usage dump, and the comma-separated lists of ``--scenarios`` / ``--controllers``.
"""

from __future__ import annotations

import argparse
from typing import NoReturn


class UsageError(Exception):
    """Bad command line; reported in one line with exit status 2."""


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors raise :class:`UsageError` (one line, exit 2)."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def split_list(raw: str, what: str) -> list[str]:
    """The non-empty items of a comma-separated option value ``--what``.

    Raises
    ------
    UsageError
        If no item is left.
    """
    items = [x.strip() for x in raw.split(",") if x.strip()]
    if not items:
        raise UsageError(f"--{what} is empty")
    return items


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
    UsageError
        One line naming the option, the bound and the value.
    """
    if value is None:
        return
    if value < 1:
        raise UsageError(f"{option} must be >= 1, got {value}")
    if value > upper:
        raise UsageError(f"{option} must be <= {upper}, got {value}")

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

"""Progress bars of the runners (tqdm on stderr).

A bar is drawn only on a terminal: on a log file, a pipe or CI, tqdm's ``disable=None`` turns it
off (tqdm would otherwise redraw it with carriage returns), and the batch's one line per finished
run (:func:`cosim.study.batches.run_line`) is the progress in the log. :func:`quiet` (the command
line's ``--no-progress``) switches every bar of this process and of the runs it forks off.
"""

from __future__ import annotations

import sys
from typing import Any

_QUIET = False


def quiet(on: bool = True) -> None:
    """Switch every later progress bar of this process off (``on`` false: on again)."""
    global _QUIET
    _QUIET = on


def progress_bar(enabled: bool, **kw: Any) -> Any:
    """A tqdm bar on stderr: disabled when ``enabled`` is false or after :func:`quiet`, and off
    by itself when stderr is not a terminal (tqdm's ``disable=None``)."""
    from tqdm import tqdm  # lazy: only a run with a progress bar pays for tqdm's import

    disable: bool | None = None if enabled and not _QUIET else True
    return tqdm(disable=disable, file=sys.stderr, dynamic_ncols=True, **kw)

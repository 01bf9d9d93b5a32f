"""Progress bars of the runners (tqdm on stderr).

A bar is drawn only on a terminal: on a log file, a pipe or CI, tqdm's ``disable=None`` turns it
off (tqdm would otherwise redraw it with carriage returns), and the batch's one line per finished
run (:func:`cosim.study.batches.run_line`) is the progress in the log. The command line's
``--no-progress`` (:func:`set_mode` ``"never"``) switches every bar of this process and of the runs
it forks off; ``--progress`` (``"always"``) draws them on a pipe too, to watch it.
"""

from __future__ import annotations

import sys
from typing import Any

#: When bars are drawn (:func:`set_mode`).
MODES = ("auto", "always", "never")
_MODE = "auto"


def set_mode(mode: str) -> None:
    """``"auto"`` (on a terminal), ``"always"`` or ``"never"``, for every later bar.

    Raises
    ------
    ValueError
        For another mode.
    """
    global _MODE
    if mode not in MODES:
        raise ValueError(f"progress mode {mode!r} is not one of {', '.join(MODES)}")
    _MODE = mode


def quiet(on: bool = True) -> None:
    """Switch every later progress bar of this process off (``on`` false: back to ``auto``)."""
    set_mode("never" if on else "auto")


def disable(enabled: bool = True) -> bool | None:
    """tqdm's ``disable`` for a bar the caller wants (``enabled``) under the current mode:
    ``None`` (tqdm: off when not a terminal) in ``auto``."""
    if not enabled or _MODE == "never":
        return True
    return False if _MODE == "always" else None


def progress_bar(enabled: bool, **kw: Any) -> Any:
    """A tqdm bar on stderr: disabled when ``enabled`` is false, else as :func:`disable` says."""
    from tqdm import tqdm  # lazy: only a run with a progress bar pays for tqdm's import

    return tqdm(disable=disable(enabled), file=sys.stderr, dynamic_ncols=True, **kw)

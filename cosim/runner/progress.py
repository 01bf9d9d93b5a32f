"""Progress bars of the runners (tqdm on stderr).

A bar is drawn only on a terminal: on a log file, a pipe or CI, tqdm's ``disable=None`` turns it
off (tqdm would otherwise redraw it with carriage returns), and the batch's one line per finished
run (:func:`cosim.study.batches.run_line`) is the progress in the log. The command line's
``--no-progress`` (:func:`set_mode` ``"never"``) switches every bar of this process and of the runs
it forks off; ``--progress`` (``"always"``) draws them on a pipe too, to watch it. ``--quiet``
(:func:`quiet`) switches the bars off and the phase lines (:func:`say`: one per finished run, the
figures, the linear margins) too; warnings, errors and the last line are still written.
"""

from __future__ import annotations

import sys
from typing import Any

#: When bars are drawn (:func:`set_mode`).
MODES = ("auto", "always", "never")
_MODE = "auto"
_QUIET = False
_DASHBOARD = False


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
    """Switch every later progress bar and phase line (:func:`say`) of this process off
    (``on`` false: both back, bars in ``auto``)."""
    quiet_lines(on)
    set_mode("never" if on else "auto")


def quiet_lines(on: bool) -> None:
    """Phase lines (:func:`say`) off (``on``) or on, the bars left as they are."""
    global _QUIET
    _QUIET = on


def show_dashboard(on: bool = True) -> None:
    """``--dashboard``: the dask runner says its dashboard's address once connected
    (:class:`cosim.runner.cluster.DaskRunner`)."""
    global _DASHBOARD
    _DASHBOARD = on


def dashboard_wanted() -> bool:
    """Whether :func:`show_dashboard` is on."""
    return _DASHBOARD


def say(line: str, asked: bool = False) -> None:
    """A phase line on stderr (``drawing the figures ...``, one per finished run), written
    around a progress bar on the screen; nothing under :func:`quiet` unless ``asked`` (a line
    an option asked for, as ``--dashboard``'s). Never raises: progress output must not fail a
    batch."""
    if _QUIET and not asked:
        return
    try:
        if "tqdm" not in sys.modules:  # no bar can be on the screen: nothing to write around
            print(line, file=sys.stderr)
            return
        from tqdm import tqdm

        tqdm.write(line, file=sys.stderr)
    except Exception:
        print(line, file=sys.stderr)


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

"""The ``hsvl1-cosim`` console script (``[project.scripts]`` of ``pyproject.toml``).

Like ``python cosim/run.py``, it installs the start-up handler of the stop signals
(:func:`cosim.common.signals.install_early`: one line, then the process ends at once with
``128 + signum``, nothing written) *before* it imports the master, so that Ctrl-C, SIGTERM or
SIGHUP during the imports ends it quietly instead of with a traceback; then it runs
:func:`cosim.run.console`, whose :func:`cosim.run.main` replaces that handler with the batch's.
"""

from __future__ import annotations


def main() -> None:
    """Start-up handler, then the command line (:func:`cosim.run.console`; never returns)."""
    from cosim.common.signals import install_early  # tiny: signal and threading only

    install_early("hsvl1-cosim")
    from cosim.run import console

    console("hsvl1-cosim")

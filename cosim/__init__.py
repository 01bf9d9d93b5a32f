"""Co-simulation master of the hypersonic L1 project, in layers (README.md, "Architecture").

Each subpackage may import only those listed after it; the import contract in ``pyproject.toml``
(``lint-imports``) checks it, and nothing below :mod:`cosim.study` imports the vehicle's core.

Entry points
    :mod:`cosim.console` (``hsvl1-cosim``), :mod:`cosim.run` (``python cosim/run.py``),
    :mod:`cosim.api` (the Python API: :func:`cosim.api.run`, :func:`cosim.api.plan`).
:mod:`cosim.study`
    The paper's study: scenarios, metrics, reports, figures, campaigns, the robustness envelope.
:mod:`cosim.cli`
    Command-line plumbing: one parser with subcommands, one-line errors, argument checks.
:mod:`cosim.batch`
    A batch's output directory (ownership, staging, commit) and its outcome (exit status, last
    line).
:mod:`cosim.runner`
    How a list of runs is executed: forked children locally, a dask cluster with ``--scheduler``.
:mod:`cosim.engine`
    One run: the schedule and loop, the FMI engine (fmpy), the direct engine (core blocks).
:mod:`cosim.system`
    The system description (SSP/SSD), unit declarations, bounded archives, the unpack cache.
:mod:`cosim.common`
    Shared types and constants, stop signals, the temporary root, atomic file output.
"""

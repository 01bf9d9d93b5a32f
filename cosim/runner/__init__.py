"""Runners: how a list of run specs is executed (cosim/README.md, "How a run is executed").

- :mod:`cosim.runner.execution`: the :class:`~cosim.runner.execution.Runner` protocol,
  ``pick_runner`` and :func:`~cosim.runner.execution.execute`, which runs on it; ``batch_error``.
- :mod:`cosim.runner.isolation`: every run in a forked child (crash isolation, time limit) and
  the local runner, :class:`~cosim.runner.isolation.LocalRunner`.
- :mod:`cosim.runner.cluster`: the dask runner for an existing cluster (``--scheduler``),
  :class:`~cosim.runner.cluster.DaskRunner`, and what its workers run.
- :mod:`cosim.runner.progress`: the tqdm bars.
"""

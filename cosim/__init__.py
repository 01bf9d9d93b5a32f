"""Co-simulation master of the hypersonic L1 project.

Modules
-------
ssp
    Read an SSP archive (or a bare SSD) into a :class:`~cosim.system.ssp.SystemDescription`.
scenarios
    The six scenarios of SPEC section 4, the controller configurations, the divergence envelope
    and the Monte-Carlo switches (``scenarios.toml``).
units
    What the master learns about a unit without naming it: timing, core block (``unit.toml``).
schedule
    Signal layout and the execution order (derived from the SSD and the units' timing).
master
    The FMI engine (fmpy ``FMU2Slave``), fixed step, Gauss-Seidel or Jacobi.
direct
    The same core blocks driven in-process without FMI (``--engine direct``).
metrics, results_io, plots
    Eq. 28 of the paper, the output files of SPEC section 6 and the figures.
execution
    Runs executed in parallel worker processes through dask.distributed.
api
    The Python API: :func:`cosim.study.api.run` (arrays and metrics back),
    :func:`cosim.study.api.plan`.
run
    The command line (``python cosim/run.py``, console script ``hsvl1-cosim``).
"""

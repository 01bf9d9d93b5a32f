"""Co-simulation master of the hypersonic L1 project.

Modules
-------
ssp
    Read an SSP archive (or a bare SSD) into a :class:`~cosim.ssp.SystemDescription`.
scenarios
    The six scenarios of SPEC section 4 and the two controller configurations (``scenarios.toml``).
schedule
    Signal layout and execution order shared by both engines.
master
    The FMI engine (fmpy ``FMU2Slave``), fixed step, Gauss-Seidel or Jacobi.
direct
    The same core blocks driven in-process without FMI (``--engine direct``).
metrics, results_io, plots
    Eq. 28 of the paper, the output files of SPEC section 6 and the figures.
execution
    Runs executed in parallel worker processes through dask.distributed.
run
    The command line (``python cosim/run.py``).
"""

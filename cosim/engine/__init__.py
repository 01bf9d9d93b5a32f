"""One run of a system: the schedule, the loop and the two engines that drive it.

- :mod:`cosim.engine.schedule`: signal layout, execution order, start values, and the one run
  both engines share (``simulate``: initialization sweeps, the fixed-step loop, the result).
- :mod:`cosim.engine.fmi`: the FMI engine (fmpy ``FMU2Slave`` per component), with the compiled
  macro step ``_fmi_step`` where it is built.
- :mod:`cosim.engine.direct`: the same core blocks in-process, without FMI (``--engine direct``).
- :mod:`cosim.engine.dispatch`: ``run_one``, the spec's engine (its ``setup``), ``simulate``, then
  the spec's reducer; never raises.
- :mod:`cosim.engine.breadcrumb`: where a run is (unit, call, step), readable after a crash.
"""

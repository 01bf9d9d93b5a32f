"""Design study of the L1 filters for robustness (issue #22, ``hsvl1-cosim study``).

A candidate is a set of start values of the L1 units (``[study.axes]`` of ``scenarios.toml``) on
top of a configuration (``[study] variants``); nothing in the core changes. Each candidate is
evaluated in stages, each on the results of the one before (``[study]``):

1. :mod:`.linear_screen`: gain, phase and delay margins at each loop break, nominal and the
   design corners (:mod:`cosim.study.envelope.linear`, python-control);
2. :mod:`.simulated`: the Tables 4-5 runs of scenarios I-VI (seed 1, 300 s), the simulated delay
   margin on both commands in scenarios I-IV (:mod:`cosim.study.envelope.delay_margin`, the
   loss-of-control criterion of docs/judgment.md) and the scenario-VI loss rate with its Wilson
   interval, all on the execution layer (:func:`cosim.runner.execution.execute`);
3. :mod:`.selection`: the requirements (``[study.targets]``), the Pareto front and the chosen
   design;
4. :mod:`.command`: the command and ``OUT/study/`` (table, figure, README).
"""

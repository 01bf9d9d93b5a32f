"""The study: the paper's six scenarios and what this project adds on top (built on the master).

- :mod:`cosim.study.scenarios` (+ ``scenarios.toml``): scenarios, controller configurations,
  the divergence envelope, Monte-Carlo switches; one declared schema.
- :mod:`cosim.study.api`: ``plan`` and ``run`` (re-exported by :mod:`cosim.api`).
- :mod:`cosim.study.command`: the subcommands ``run``, ``campaign``, ``envelope``, ``report``.
- :mod:`cosim.study.batches`: the scenario-matrix batch and the campaign batch.
- :mod:`cosim.study.metrics`, :mod:`cosim.study.results_io`: eq. 28 of the paper, the tables and
  time series.
- :mod:`cosim.study.plots`: the figures; :mod:`cosim.study.report`,
  :mod:`cosim.study.design_report` and :mod:`cosim.study.rendering` (+ ``templates/``): the
  README and ``design.md`` of a results directory.
- :mod:`cosim.study.montecarlo`: campaigns over seeds; :mod:`cosim.study.reducers`: what a
  campaign run keeps, computed in the worker; :mod:`cosim.study.authority` and
  :mod:`cosim.study.verdicts`: the authority test of a lost run.
- :mod:`cosim.study.envelope`: delay margins, linear margins, fault-severity maps.
- :mod:`cosim.study.solver_cache_update`: rewrites the core's solver cache.
"""

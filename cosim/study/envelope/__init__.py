"""Robustness envelope of the controllers (``hsvl1-cosim envelope``).

- :mod:`~cosim.study.envelope.delay_margin`: time-delay margin by simulation.
- :mod:`~cosim.study.envelope.linear`: gain, phase and delay margins of the sampled loop.
- :mod:`~cosim.study.envelope.severity`: fault-severity maps.
- :mod:`~cosim.study.envelope.campaign_authority`: the authority test of a campaign's lost runs.
- :mod:`~cosim.study.envelope.options`, :mod:`~cosim.study.envelope.command`: its options and
  the batch that writes ``OUT/envelope/``.
"""

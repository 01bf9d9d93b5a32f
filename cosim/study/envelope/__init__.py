"""Robustness envelope of the two controllers (issue 13).

One concern per module: :mod:`~cosim.study.envelope.delay_margin` (time-delay margin by simulation),
:mod:`~cosim.study.authority` (is a lost run authority-limited or controller-lost),
:mod:`~cosim.study.envelope.command` (``hsvl1-cosim envelope`` = ``python cosim/run.py --envelope``)
with its options in :mod:`~cosim.study.envelope.options`.
"""

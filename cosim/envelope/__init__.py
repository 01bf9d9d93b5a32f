"""Robustness envelope of the two controllers (issue 13).

One concern per module: :mod:`~cosim.envelope.delay_margin` (time-delay margin by simulation),
:mod:`~cosim.envelope.authority` (is a lost run authority-limited or controller-lost),
:mod:`~cosim.envelope.command` (``python cosim/run.py --envelope``).
"""

"""The options of ``hsvl1-cosim study`` (:mod:`cosim.study.design_study.command`), apart from
the command so that building the command line imports nothing heavy (the study loads
python-control, matplotlib and the campaign code only when it runs: tests/cosim/test_startup.py).
"""

from __future__ import annotations

import argparse

from cosim.cli.commands import add_progress_options
from cosim.common.types import ENGINES
from cosim.study.api import DEFAULT_SSP
from cosim.study.envelope.options import DEFAULT_DELAY_SSP


def add_options(p: argparse.ArgumentParser) -> None:
    """Options of ``study``."""
    p.add_argument("out", nargs="?", default="results", metavar="OUT",
                   help="output root; the study writes OUT/study/ (default: results)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: number of cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of an existing dask scheduler (the runs; the linear screen "
                        "runs on this machine)")
    p.add_argument("--engine", default="direct", choices=ENGINES,
                   help="engine of the runs (default: direct, the fast path)")
    p.add_argument("--t-end", type=float, default=None,
                   help="horizon [s] (default: the experiment file's, 300; Tables 4-5 are 300-s "
                        "runs)")
    p.add_argument("--ssp", default=None, help=f"system (default: {DEFAULT_SSP})")
    p.add_argument("--delay-ssp", default=None,
                   help=f"system with the transport delay (default: {DEFAULT_DELAY_SSP})")
    add_progress_options(p)

"""Options of the envelope batch (``hsvl1-cosim envelope``, ``cosim/run.py --envelope``).

Apart from :mod:`cosim.study.envelope.command` so that the one parser of the command line
(:mod:`cosim.study.command`) is built without importing python-control and matplotlib.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.cli.commands import add_flag, add_progress_options
from cosim.cli.defaults import OUT_HELP
from cosim.common.types import ENGINES

#: The system with a transport delay the search runs on (``--ssp``), relative to the working
#: directory, else to the checkout (:func:`unitdecl.checkout.checkout_root`).
DEFAULT_DELAY_SSP = Path("build") / "HypersonicL1Delay.ssp"


def add_options(p: argparse.ArgumentParser) -> None:
    """Add the envelope's options to ``p`` (``--envelope`` hidden: it selects the command in the
    flag form). ``--engine`` is checked like the matrix's, in the words of the Python API."""
    add_flag(p, "--envelope")
    p.add_argument("--scenarios", default=None,
                   help="comma-separated roman numerals (default: all)")
    p.add_argument("--controllers", default=None,
                   help="comma-separated configurations (default: all of scenarios.toml)")
    p.add_argument("--t-end", type=float, default=None, help="horizon [s] (default 300)")
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument("--out", default=None, help=OUT_HELP)
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: number of cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of an existing dask scheduler")
    p.add_argument("--engine", default="direct", metavar="{" + ",".join(ENGINES) + "}",
                   help="engine of the runs (default: direct)")
    p.add_argument("--ssp", default=None, help=f"system with a delay (default {DEFAULT_DELAY_SSP})")
    p.add_argument("--delay-limit", type=float, default=0.5,
                   help="largest delay searched [s] (default 0.5)")
    p.add_argument("--arity", type=int, default=1,
                   help="delays per cell and search level (default 1: bisection)")
    p.add_argument("--campaign", default=None, metavar="RUNS_CSV",
                   help="also run the authority test on the lost runs of this Monte-Carlo "
                        "runs.csv (its campaign.json gives the system and horizon)")
    add_progress_options(p)
    p.add_argument("--no-linear", action="store_true",
                   help="skip the linear margins of the sampled loop (linear_margins.csv)")
    p.add_argument("--no-maps", action="store_true",
                   help="skip the fault-severity maps (severity_map.csv)")
    p.add_argument("--map-seeds", type=int, default=None, metavar="N",
                   help="seeds per cell of a random map setting (default: scenarios.toml)")
    p.add_argument("--map-t-end", type=float, default=None, metavar="T",
                   help="horizon of the map runs [s] (default: --t-end)")

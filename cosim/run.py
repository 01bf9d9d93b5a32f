"""Command line of the co-simulation master (``cosim/README.md``, "Command line").

Usage (from the repository root; ``hsvl1-cosim`` is the same command, installed by the
package). One parser with the subcommands of :mod:`cosim.study.command`::

    python cosim/run.py run                              # all six scenarios, all controllers
    python cosim/run.py run --scenarios I,V --t-end 60 --no-plots
    python cosim/run.py campaign --seeds 50 --seed 1000  # OUT/montecarlo/
    python cosim/run.py envelope --workers 2             # delay margins, OUT/envelope/
    python cosim/run.py report results                   # results/design.md
    python cosim/run.py COMMAND --help                   # its options

and the flag form without a command name, as it always was::

    python cosim/run.py                                  # = run
    python cosim/run.py --engine direct --scheme jacobi --set Component.variable=8
    python cosim/run.py --ssp build/HypersonicL1Delay.ssp --set Component.variable=0.05
    python cosim/run.py --monte-carlo 50 --seed 1000 --out results   # = campaign --seeds 50
    python cosim/run.py --envelope --workers 2           # = envelope

Exit status: 0 when every run finished (``ok`` or ``unstable``), 1 when a run failed with an error
or the batch stopped on an error (cluster, writing), 2 for bad options, an unusable system or an
unusable ``--out`` (one-line message on stderr, nothing simulated), ``128 + signum`` on a stop
signal: 130 Ctrl-C (SIGINT), 143 SIGTERM, 129 SIGHUP (what finished is saved;
:mod:`cosim.common.signals`). The output directory is replaced as a whole at the end of a batch
(:mod:`cosim.batch.output_dir`, :mod:`cosim.study.batches`).
"""

from __future__ import annotations

if __name__ == "__main__":  # a stop signal before main() installs its handlers: quiet exit
    from cosim.common.signals import install_early  # tiny: signal and threading only

    install_early("cosim/run.py")  # 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP

import logging  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from typing import NoReturn  # noqa: E402

from cosim.common import signals  # noqa: E402
from cosim.common.scratch import ScratchRoot  # noqa: E402
from cosim.common.signals import install_stop_handlers  # noqa: E402
from cosim.study.command import command_line  # noqa: E402

PROG = "cosim/run.py"


def main(argv: Sequence[str] | None = None, prog: str = PROG) -> int:
    """Entry point; returns the exit status (module docstring, ``cosim/README.md``).

    The batch runs inside a private temporary root (:class:`cosim.common.scratch.ScratchRoot`,
    removed on every exit path) and writes through the output model of
    :mod:`cosim.batch.output_dir`. A stop signal is only recorded (:mod:`cosim.common.signals`):
    planning ends with a look at it; the batch and its runners poll it. The command line is parsed
    in either spelling (subcommand or flag form) and run by
    :meth:`cosim.cli.commands.CommandLine.main`.
    """
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    install_stop_handlers()  # replaces the start-up handler: a signal from here on is recorded
    try:
        with ScratchRoot():
            return command_line(prog).main(list(sys.argv[1:] if argv is None else argv))
    except KeyboardInterrupt as exc:  # recorded before the temporary root was whole
        signum = signals.signum_of(exc)
        print(f"{prog}: {signals.cause(signum)}", file=sys.stderr)
        return signals.exit_status(signum)


def console(prog: str = PROG) -> NoReturn:
    """:func:`main`, then exit: what ``hsvl1-cosim`` runs (through :mod:`cosim.console`, which
    installs the start-up signal handler before importing this module, and names the program
    ``hsvl1-cosim`` in usage lines and messages)."""
    status = main(prog=prog)
    signals.ignore_stop_signals()  # the batch has ended: a late Ctrl-C or SIGTERM is moot
    sys.exit(status)


if __name__ == "__main__":
    console()

"""Subcommands of one command line: a registry, the one parser, and the flag form beside it.

A :class:`Command` names a subcommand, adds its options to its sub-parser and runs the parsed
options. :class:`CommandLine` builds the one parser (``argparse`` sub-parsers, as PythonFMU's own
command line does) and reads two spellings of the same commands:

* the subcommand form ``PROG NAME [OPTIONS]``;
* the flag form ``PROG [OPTIONS]``, without a command name (the spelling that came first): the
  command that one of its ``flags`` selects (``--envelope``, say), else the ``default`` one.

Messages start with the command as it was spelled (``PROG``, ``PROG --envelope`` or ``PROG NAME``);
a bad command line is one line on stderr and exit status 2 (``cosim/README.md``, "Exit codes").
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from cosim.batch.outcome import BatchOutcome
from cosim.cli.parsing import OneLineParser, UsageError
from cosim.common.signals import signum_of

#: What a command planned: called without arguments, it runs and returns the exit status (a
#: batch, once every option was checked; cosim/README.md, "One run's path").
Work = Callable[[], int]


@dataclass(frozen=True)
class Command:
    """One subcommand.

    Parameters
    ----------
    name : str
        Its name on the command line.
    help : str
        One line for the list of commands (``PROG --help``).
    add_options : callable
        ``add_options(parser)`` adds its options to its sub-parser.
    run : callable
        ``run(args, prog)`` with the parsed options (``prog`` starts its messages): the exit
        status, or the work it planned (:data:`Work`), which :meth:`CommandLine.main` then runs.
    description : str, optional
        The text of ``PROG NAME --help`` (default: ``help``).
    """

    name: str
    help: str
    add_options: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace, str], int | Work]
    description: str | None = None


@dataclass(frozen=True)
class Invocation:
    """A parsed command line: the command, its options and the start of its messages."""

    command: Command
    args: argparse.Namespace
    prog: str


@dataclass(frozen=True)
class CommandLine:
    """The one parser of ``commands`` and its two spellings (module docstring).

    Parameters
    ----------
    prog : str
        The program's name in usage lines and messages.
    description : str
        The text of ``PROG --help`` above the list of commands.
    commands : sequence of Command
        The subcommands, in the order ``PROG --help`` lists them.
    default : str
        The command of the flag form when none of ``flags`` is given.
    flags : mapping of str to str
        Flag (an exact argument, e.g. ``--envelope``) to the command it selects in the flag form;
        the command's own options accept the flag.
    epilog : str, optional
        Text below the list of commands in ``PROG --help``.
    version : str, optional
        What ``PROG --version`` prints after the program's name (no ``--version`` without it).
    """

    prog: str
    description: str
    commands: Sequence[Command]
    default: str
    flags: Mapping[str, str] = field(default_factory=dict)
    epilog: str | None = None
    version: str | None = None

    def command(self, name: str) -> Command:
        """The command called ``name`` (KeyError if none)."""
        return {c.name: c for c in self.commands}[name]

    def parser(self) -> argparse.ArgumentParser:
        """The one parser: a sub-parser per command, errors as :class:`UsageError`."""
        p = OneLineParser(prog=self.prog, description=self.description, epilog=self.epilog,
                          formatter_class=argparse.RawDescriptionHelpFormatter)
        if self.version is not None:
            p.add_argument("--version", action="version", version=f"%(prog)s {self.version}")
        sub = p.add_subparsers(dest="command", metavar="COMMAND", title="commands",
                               parser_class=OneLineParser)
        for c in self.commands:
            sp = sub.add_parser(c.name, help=c.help, description=c.description or c.help)
            c.add_options(sp)
        return p

    def spelled(self, argv: Sequence[str]) -> tuple[list[str], str]:
        """``argv`` in the subcommand form, and the start of its messages.

        The first argument names the command, asks for help (``-h``, ``--help``) or is taken as a
        bad command name (the parser refuses it); otherwise ``argv`` is the flag form.
        """
        names = {c.name for c in self.commands}
        if argv and argv[0] in names:
            return list(argv), f"{self.prog} {argv[0]}"
        if argv and (argv[0] in ("-h", "--help", "--version") or not argv[0].startswith("-")):
            return list(argv), self.prog
        for flag, name in self.flags.items():
            if flag in argv:
                return [name, *argv], f"{self.prog} {flag}"
        return [self.default, *argv], self.prog

    def parse(self, argv: Sequence[str]) -> Invocation:
        """Parse either spelling (:meth:`spelled`).

        Raises
        ------
        UsageError
            A bad command name, option or value (one line).
        """
        full, prog = self.spelled(argv)
        args = self.parser().parse_args(full)
        return Invocation(self.command(args.command), args, prog)

    def main(self, argv: Sequence[str]) -> int:
        """Parse ``argv``, run its command (and the work it planned); returns the exit status
        (2: a bad command line, one line on stderr; ``128 + signum``: a stop while parsing)."""
        prog = self.spelled(argv)[1]
        try:
            inv = self.parse(argv)
        except UsageError as exc:
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as exc:  # nothing run, nothing written
            end = BatchOutcome(prog, signum=signum_of(exc))
            print(end.nothing_written(), file=sys.stderr)
            return end.status
        todo = inv.command.run(inv.args, inv.prog)
        return todo if isinstance(todo, int) else todo()


def package_version(dist: str = "hypersonic-l1-cosim") -> str:
    """The installed version of the distribution ``dist`` (``"unknown"`` when not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return "unknown"


def add_flag(parser: argparse.ArgumentParser, flag: str) -> None:
    """Accept the flag that selects a command in the flag form (hidden from its help)."""
    parser.add_argument(flag, action="store_true", help=argparse.SUPPRESS)


def add_progress_options(parser: argparse.ArgumentParser) -> None:
    """``--no-progress``, ``--progress`` and ``--quiet`` (one of them; default: bars on a
    terminal only, :mod:`cosim.runner.progress`)."""
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--no-progress", action="store_true",
                   help="no progress bars (they are off by themselves when stderr is not a "
                        "terminal)")
    g.add_argument("--progress", action="store_true",
                   help="progress bars even when stderr is not a terminal (to watch a pipe)")
    g.add_argument("--quiet", action="store_true",
                   help="no progress bars and no phase lines (one per run, figures, linear "
                        "margins): only warnings, errors and the last line")
    parser.add_argument("--dashboard", action="store_true",
                        help="print the address of dask's dashboard (with --scheduler; local "
                             "runs are forked processes of this one and have no dashboard)")


def progress_mode(args: argparse.Namespace) -> str:
    """The :func:`cosim.runner.progress.set_mode` mode of parsed options (``--quiet``: see
    :func:`apply_progress_options`)."""
    if getattr(args, "no_progress", False) or getattr(args, "quiet", False):
        return "never"
    return "always" if getattr(args, "progress", False) else "auto"


def apply_progress_options(args: argparse.Namespace) -> None:
    """Set this process's progress output from parsed options: the bars' mode
    (:func:`progress_mode`) and, with ``--quiet``, no phase lines either."""
    from cosim.runner import progress

    progress.set_mode(progress_mode(args))
    progress.quiet_lines(bool(getattr(args, "quiet", False)))
    dashboard = bool(getattr(args, "dashboard", False))
    progress.show_dashboard(dashboard)
    if dashboard and getattr(args, "scheduler", None) is None:
        progress.say("--dashboard: no dask dashboard for local runs (forked processes of this "
                     "one, no dask); give --scheduler ADDRESS to run on a dask cluster",
                     asked=True)

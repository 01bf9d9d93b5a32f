"""Command-line plumbing, generic: no scenario and no model is named here.

- :mod:`cosim.cli.commands`: one parser with subcommands (``CommandLine``, ``Command``), the old
  flag spelling mapped onto them.
- :mod:`cosim.cli.parsing`: the one-line-error parser, ``UsageError``, list splitting.
- :mod:`cosim.cli.validation`: checks made before anything is simulated (values, ranges, counts,
  the system's connections, ``--scheduler``).
"""

"""The Python API of the master, for scripts and notebooks: :func:`run`, :func:`plan`,
:class:`Simulation` (defined in :mod:`cosim.study.api`; this module only names them, so that
``from cosim.api import run`` stays the short form)."""

from cosim.study.api import DEFAULT_SSP, Simulation, default_ssp, plan, run

__all__ = ["DEFAULT_SSP", "Simulation", "default_ssp", "plan", "run"]

"""The Python API of the master, for scripts and notebooks: :func:`run`, :func:`run_many`,
:func:`plan`, :func:`compare`, :class:`Simulation` (defined in :mod:`cosim.study.api`; this
module only names them, so that ``from cosim.api import run`` stays the short form)."""

from cosim.study.api import DEFAULT_SSP, Simulation, compare, default_ssp, plan, run, run_many

__all__ = ["DEFAULT_SSP", "Simulation", "compare", "default_ssp", "plan", "run", "run_many"]

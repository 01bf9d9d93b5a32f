"""The compiled block kernels of the core, and whether this process uses them.

Every block of the core is written in plain Python, which is the *reference*. Where the editable
install (or an FMU build) has compiled them, Cython twins of the per-step computations run instead,
bit-identical to the reference (same operations in the same order, no contraction into fused
multiply-adds, the same libm functions; see each ``.pyx`` module's docstring):

=========================  ==========================================================
module                     twin of
=========================  ==========================================================
``_rk4_kernel``            the vehicle's RK4 and its time-varying coefficients
                           (:func:`hsvl1.model.rk4_hold_python`; loaded by
                           :mod:`hsvl1.model` itself), and the trim residual
                           (:func:`hsvl1.trim.trim_residual`)
``_processes_kernel``      the rest of :meth:`hsvl1.vehicle.Vehicle.do_step`: the scenario
                           processes' disturbances and effectiveness, the actuator limits,
                           the diagnostic outputs
``_baseline_kernel``       :meth:`hsvl1.baseline.BaselineController.do_step`
``_l1_kernel``             :meth:`hsvl1.l1_blocks._L1Block.do_step` of the three augmenters,
                           every mode (accumulator, saturation awareness, allocation, hedge)
``_reference_kernel``      :meth:`hsvl1.reference.ReferenceGenerator.do_step`
``_delay_kernel``          :meth:`hsvl1.delay.TransportDelay.do_step`
=========================  ==========================================================

A kernel takes the common path of a step only: it reads the block's state from the block's own
Python attributes into C (its ``load``), steps there and writes it back (``store``), so
:meth:`get_state`, :meth:`set_state` and every attribute keep their meaning. Called from Python
(:meth:`do_step`, the FMU) a kernel loads and stores around every step; a compiled master loop
(the direct engine's, ``cosim/engine/_direct_loop.pyx``) takes the kernel's C step through
:meth:`hsvl1.block.Block.unit_kernel` (a capsule, ``_unit_kernel.pxi``) and loads and stores
once per chunk of steps. Whatever is unusual (a refused input, a step the reference would end
with an exception, an input row of another length) it leaves to the reference: it answers "not
handled" before it has changed anything, and the block runs its Python step, which raises or
computes exactly as without the kernel.

Set ``HSVL1_PURE_PYTHON=1`` to run the reference everywhere (also the vehicle's RK4,
:data:`hsvl1.model.KERNEL`). :data:`ENABLED` is read when a block is built, so a test may switch
the block kernels off for the blocks it builds afterwards.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import os
import sys
from collections.abc import Sequence
from types import ModuleType

#: ``HSVL1_PURE_PYTHON=1`` in the environment: every block runs its Python reference.
FORCE_PYTHON = os.environ.get("HSVL1_PURE_PYTHON", "") not in ("", "0")

#: Whether blocks built from now on use their compiled kernel where it is built.
ENABLED = not FORCE_PYTHON


def load(name: str) -> ModuleType | None:
    """The compiled module ``name`` of this package (e.g. ``"_l1_kernel"``), or ``None`` when it
    is not built (or built for another Python).

    Inside an FMU this package has a per-build name (``hsvl1_<hash>``, build_fmus.py), but Cython
    also files the module under the name it was compiled with (``hsvl1.<name>``) when that entry
    is free; it would then shadow the host's own kernel (docs/architecture.md, "Isolated code per
    FMU"). That alias is taken back here, as :mod:`hsvl1.model` does for the vehicle kernel.
    """
    try:
        module = importlib.import_module(f".{name}", __package__)
    except ImportError:
        return None
    alias = f"hsvl1.{name}"
    if __package__ != "hsvl1" and sys.modules.get(alias) is module:
        del sys.modules[alias]
    return module


def missing(names: Sequence[str]) -> list[str]:
    """The modules among ``names`` (a block's ``KERNELS``) that are not built for this
    interpreter: the block runs its Python reference there."""
    return [name for name in names if load(name) is None]


def missing_warning(model: str, names: Sequence[str]) -> str | None:
    """The one warning an FMU of ``model`` logs when a kernel of ``names`` is missing (``None``
    when all are there, or when ``HSVL1_PURE_PYTHON`` asked for the reference)."""
    gone = [] if FORCE_PYTHON else missing(names)
    if not gone:
        return None
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    listed = ", ".join(f"{name} ({name}{suffix})" for name in gone)
    return (f"{model}: compiled kernel{'s' if len(gone) > 1 else ''} {listed} not available "
            f"for this Python ({sys.version.split()[0]}); the unit runs its pure-Python "
            "reference: the same results, several times slower (hsvl1/kernels.py)")


def active(module: ModuleType | None) -> ModuleType | None:
    """``module`` when block kernels are :data:`ENABLED`, else ``None`` (read at block build)."""
    return module if ENABLED else None

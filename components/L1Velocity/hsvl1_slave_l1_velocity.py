"""PythonFMU slave of the ``L1Velocity`` FMU: L1 augmenter, velocity channel
(docs/spec.md, section 3).

All arithmetic lives in :class:`hsvl1.l1_blocks.L1Velocity`; :class:`hsvl1.fmi_adapter.BlockSlave`
maps it to FMI. The module name is unique among the project's FMUs (PythonFMU caches slave modules
by name).
"""

from hsvl1 import l1_blocks as core
from hsvl1.fmi_adapter import BlockSlave, pin_script_globals

pin_script_globals(globals())  # PythonFMU 0.7.0 workaround, see the function's docstring


class L1Velocity(BlockSlave):
    """FMI 2.0 co-simulation unit wrapping :class:`hsvl1.l1_blocks.L1Velocity`."""

    BLOCK = core.L1Velocity

"""PythonFMU slave of the ``ReferenceGenerator`` FMU: reference step schedule and command
filters (docs/spec.md, section 5).

All arithmetic lives in :class:`hsvl1.reference.ReferenceGenerator`;
:class:`hsvl1.fmi_adapter.BlockSlave` maps it to FMI. The module name is unique among the project's
FMUs (PythonFMU caches slave modules by name).
"""

from hsvl1 import reference as core
from hsvl1.fmi_adapter import BlockSlave, pin_script_globals

pin_script_globals(globals())  # PythonFMU 0.7.0 workaround, see the function's docstring


class ReferenceGenerator(BlockSlave):
    """FMI 2.0 co-simulation unit wrapping :class:`hsvl1.reference.ReferenceGenerator`."""

    BLOCK = core.ReferenceGenerator

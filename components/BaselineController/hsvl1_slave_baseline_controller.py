"""PythonFMU slave of the ``BaselineController`` FMU: pole-placement baseline controller
(docs/spec.md, section 3).

All arithmetic lives in :class:`hsvl1.baseline.BaselineController`;
:class:`hsvl1.fmi_adapter.BlockSlave` maps it to FMI. The module name is unique among the project's
FMUs (PythonFMU caches slave modules by name).
"""

from hsvl1 import baseline as core
from hsvl1.fmi_adapter import BlockSlave, pin_script_globals

pin_script_globals(globals())  # PythonFMU 0.7.0 workaround, see the function's docstring


class BaselineController(BlockSlave):
    """FMI 2.0 co-simulation unit wrapping :class:`hsvl1.baseline.BaselineController`."""

    BLOCK = core.BaselineController

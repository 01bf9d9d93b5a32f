"""PythonFMU slave of the ``TransportDelay`` FMU: pure transport delay of the actuator
commands (time-delay margins).

All arithmetic lives in :class:`hsvl1.delay.TransportDelay`; :class:`hsvl1.fmi_adapter.BlockSlave`
maps it to FMI. The module name is unique among the project's FMUs (PythonFMU caches slave modules
by name).
"""

from hsvl1 import delay as core
from hsvl1.fmi_adapter import BlockSlave, pin_script_globals

pin_script_globals(globals())  # PythonFMU 0.7.0 workaround, see the function's docstring


class TransportDelay(BlockSlave):
    """FMI 2.0 co-simulation unit wrapping :class:`hsvl1.delay.TransportDelay`."""

    BLOCK = core.TransportDelay

"""PythonFMU slave of the ``HypersonicVehicle`` FMU: curve-fitted flexible hypersonic vehicle
with actuators and scenario processes (docs/spec.md, sections 2 and 4).

All arithmetic lives in :class:`hsvl1.vehicle.Vehicle`; :class:`hsvl1.fmi_adapter.BlockSlave` maps
it to FMI. The module name is unique among the project's FMUs (PythonFMU caches slave modules by
name).
"""

from hsvl1 import vehicle as core
from hsvl1.fmi_adapter import BlockSlave, pin_script_globals

pin_script_globals(globals())  # PythonFMU 0.7.0 workaround, see the function's docstring


class HypersonicVehicle(BlockSlave):
    """FMI 2.0 co-simulation unit wrapping :class:`hsvl1.vehicle.Vehicle`."""

    BLOCK = core.Vehicle

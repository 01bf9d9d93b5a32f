"""Test FMU L1FlightPath: the dummy core block DummyL1FlightPath behind the generic adapter."""

from hsvl1_cosimtest_adapter import BlockSlave
from hsvl1_cosimtest_dummies import DummyL1FlightPath


class L1FlightPath(BlockSlave):
    BLOCK = DummyL1FlightPath

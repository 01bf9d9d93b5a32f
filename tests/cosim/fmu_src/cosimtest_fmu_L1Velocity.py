"""Test FMU L1Velocity: the dummy core block DummyL1Velocity behind the generic adapter."""

from hsvl1_cosimtest_adapter import BlockSlave
from hsvl1_cosimtest_dummies import DummyL1Velocity


class L1Velocity(BlockSlave):
    BLOCK = DummyL1Velocity

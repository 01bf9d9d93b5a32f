"""Test FMU L1Pitch: the dummy core block DummyL1Pitch behind the generic adapter."""

from hsvl1_cosimtest_adapter import BlockSlave
from hsvl1_cosimtest_dummies import DummyL1Pitch


class L1Pitch(BlockSlave):
    BLOCK = DummyL1Pitch

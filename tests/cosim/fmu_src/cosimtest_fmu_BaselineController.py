"""Test FMU BaselineController: the dummy core block DummyBaseline behind the generic adapter."""

from hsvl1_cosimtest_adapter import BlockSlave
from hsvl1_cosimtest_dummies import DummyBaseline


class BaselineController(BlockSlave):
    BLOCK = DummyBaseline

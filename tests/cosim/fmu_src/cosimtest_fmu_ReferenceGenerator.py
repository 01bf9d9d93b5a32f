"""Test FMU ReferenceGenerator: the dummy core block DummyReference behind the generic adapter."""

from hsvl1_cosimtest_adapter import BlockSlave
from hsvl1_cosimtest_dummies import DummyReference


class ReferenceGenerator(BlockSlave):
    BLOCK = DummyReference

"""Test FMU HypersonicVehicle: the dummy core block DummyVehicle behind the generic adapter."""

from hsvl1_cosimtest_adapter import BlockSlave
from hsvl1_cosimtest_dummies import DummyVehicle


class HypersonicVehicle(BlockSlave):
    BLOCK = DummyVehicle

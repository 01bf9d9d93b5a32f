"""Test FMU CommandRelay (not a unit of the project): byo_relay.CommandRelay behind the generic
test adapter."""

from byo_relay import CommandRelay as _Relay
from hsvl1_cosimtest_adapter import BlockSlave


class CommandRelay(BlockSlave):
    BLOCK = _Relay

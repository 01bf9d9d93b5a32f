"""Paths and names shared by the interoperability tests (a uniquely named module, not ``conftest``,
so that ``from interop_common import ...`` cannot pick up another test directory's conftest)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SSP = ROOT / "build" / "HypersonicL1.ssp"
FMU_DIR = ROOT / "build" / "fmus"
MODELS = ("HypersonicVehicle", "BaselineController", "L1Velocity", "L1FlightPath", "L1Pitch",
          "ReferenceGenerator")

if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))


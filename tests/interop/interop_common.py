"""Paths and names shared by the interoperability tests (a uniquely named module, not ``conftest``,
so that ``from interop_common import ...`` cannot pick up another test directory's conftest)."""

from __future__ import annotations

from pathlib import Path

from unitdecl import discover_units

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SSP = ROOT / "build" / "HypersonicL1.ssp"
FMU_DIR = ROOT / "build" / "fmus"
#: Every declared unit (``components/<Model>/unit.toml``), discovered, never listed by hand.
MODELS = tuple(u.model for u in discover_units(ROOT / "components"))



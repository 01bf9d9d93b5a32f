"""Nominal vehicle parameters (seed eqs. 1-5), read from the project's own ``data/parameters.toml``.

The TOML file is the one place where a parameter value lives; every entry keeps its unit and
provenance (``public``, ``representative`` or ``seed``). The file is read once, at import, so that
an FMU whose unpacked resources are later deleted by its host keeps working (see
``docs/pythonfmu-notes.md``: module ``__file__`` points at the first unpack directory).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

_DATA_DIR = Path(__file__).resolve().parent / "data"


@dataclass(frozen=True)
class ParameterEntry:
    """One entry of ``parameters.toml``.

    Attributes
    ----------
    name : str
        Key, e.g. ``"CL_a"``; also the FMU parameter name.
    value : float
        Nominal value in the stated unit.
    unit : str
        Unit as written in the data file.
    source : str
        Provenance: ``public``, ``representative`` or ``seed``.
    group : str
        TOML table the entry sits in (``vehicle``, ``aero``, ...).
    note : str
        Optional remark from the data file.
    """

    name: str
    value: float
    unit: str
    source: str
    group: str
    note: str = ""


def _load_entries() -> Mapping[str, ParameterEntry]:
    with open(_DATA_DIR / "parameters.toml", "rb") as stream:
        raw = tomllib.load(stream)
    entries: dict[str, ParameterEntry] = {}
    for group, table in raw.items():
        for name, item in table.items():
            entries[name] = ParameterEntry(
                name=name,
                value=float(item["value"]),
                unit=str(item["unit"]),
                source=str(item["source"]),
                group=group,
                note=str(item.get("note", "")),
            )
    return MappingProxyType(entries)


#: All entries of ``parameters.toml`` by key, read once at import.
PARAMETER_ENTRIES: Mapping[str, ParameterEntry] = _load_entries()


def load_paper_results() -> dict[str, Any]:
    """Return the paper's Tables 4 and 5 (``data/paper_results.toml``) as nested dictionaries."""
    with open(_DATA_DIR / "paper_results.toml", "rb") as stream:
        return tomllib.load(stream)


@dataclass(frozen=True)
class VehicleParameters:
    """Every physical parameter of the curve-fitted vehicle (seed eqs. 1-5), SI-free US units.

    Field names are the keys of ``parameters.toml`` and the FMU parameter names. The default of each
    field is its nominal value from the data file (see :func:`nominal`).
    """

    m: float
    Iyy: float
    S: float
    cbar: float
    zT: float
    g: float
    rho0: float
    h0: float
    hs: float
    CL_a: float
    CL_de: float
    CL_0: float
    CD_a2: float
    CD_a: float
    CD_de2: float
    CD_de: float
    CD_0: float
    CM_a2: float
    CM_a: float
    CM_0: float
    ce: float
    beta1: float
    beta2: float
    beta3: float
    beta4: float
    beta5: float
    beta6: float
    beta7: float
    beta8: float
    zeta1: float
    zeta2: float
    omega1: float
    omega2: float
    psi1: float
    psi2: float
    N1_a2: float
    N1_a: float
    N1_0: float
    N2_a2: float
    N2_a: float
    N2_0: float
    zeta_e: float
    omega_e: float
    Phi_min: float
    Phi_max: float
    tau_e: float
    de_max: float

    @classmethod
    def nominal(cls) -> VehicleParameters:
        """Nominal parameter set from ``parameters.toml``."""
        return cls(**{f.name: PARAMETER_ENTRIES[f.name].value for f in fields(cls)})

    def with_values(self, **changes: float) -> VehicleParameters:
        """Return a copy with some values replaced (unknown names raise ``TypeError``)."""
        return replace(self, **changes)

    def validate(self) -> None:
        """Refuse physically meaningless values.

        Raises
        ------
        ValueError
            Naming the first offending parameter: non-finite values, non-positive mass, inertia,
            reference area, chord, gravity, density, scale height, damping, frequencies or time
            constants, an empty ``Phi_min..Phi_max`` range or a non-positive ``de_max``.
        """
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ValueError(f"parameter {f.name} must be finite, got {value!r}")
        positive = ("m", "Iyy", "S", "cbar", "g", "rho0", "hs", "zeta1", "zeta2", "omega1",
                    "omega2", "zeta_e", "omega_e", "tau_e", "de_max")
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f"parameter {name} must be > 0, got {getattr(self, name)!r}")
        if self.Phi_max <= self.Phi_min:
            raise ValueError(
                f"parameter Phi_max ({self.Phi_max!r}) must exceed Phi_min ({self.Phi_min!r})")


#: Names of the physical vehicle parameters, in data-file order.
VEHICLE_PARAMETER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(VehicleParameters))


@dataclass(frozen=True)
class CruiseCondition:
    """Initial trimmed cruise (seed section 4.1)."""

    V_init: float = PARAMETER_ENTRIES["V_init"].value
    h_init: float = PARAMETER_ENTRIES["h_init"].value
    gamma_init: float = PARAMETER_ENTRIES["gamma_init"].value

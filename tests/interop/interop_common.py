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


#: Attempts for a fresh process that dies from a signal. PythonFMU 0.7.0 intermittently corrupts
#: the heap of processes that free its instances (glibc "corrupted double-linked list", SIGABRT,
#: typically at teardown, more often under load; README "known limits"). Such a death is
#: retried and reported as a warning; a failure with an exit status is never retried.
SIGNAL_ATTEMPTS = 5


def rerun_on_signal(proc: "subprocess.CompletedProcess", cmd: list[str], what: str,
                    **kwargs) -> "subprocess.CompletedProcess":
    """Return ``proc``, or a rerun of ``cmd`` while the process keeps dying from a signal."""
    import subprocess
    import warnings

    attempt = 1
    while proc.returncode < 0 and attempt < SIGNAL_ATTEMPTS:
        warnings.warn(f"{what} died with signal {-proc.returncode} "
                      f"({proc.stderr.strip()[-120:]!r}); attempt {attempt + 1}")
        proc = subprocess.run(cmd, capture_output=True, text=True, **kwargs)
        attempt += 1
    return proc

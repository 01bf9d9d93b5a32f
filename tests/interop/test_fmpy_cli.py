"""Every FMU simulates alone with the ``fmpy simulate`` command line, each in a fresh process.

Unconnected inputs keep their start values (trim-consistent for the controllers; the vehicle's are
0, so it flies open loop with zero commands, which is fine for 1 s). The check is that the command
succeeds, writes a result with one row per output interval and only finite values.
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest
from interop_common import FMU_DIR, MODELS

FMPY = Path(sys.executable).with_name("fmpy")


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_simulate_command_line(built, model, tmp_path):
    out = tmp_path / f"{model}.csv"
    cmd = [str(FMPY) if FMPY.exists() else "fmpy", "simulate", str(FMU_DIR / f"{model}.fmu"),
           "--stop-time", "1.0", "--output-interval", "0.01", "--output-file", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with out.open() as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert header[0] == "time" and len(header) > 1
    assert len(body) == 101, len(body)
    assert all(math.isfinite(float(x)) for row in body for x in row)

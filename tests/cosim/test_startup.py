"""Start-up of a plain single run: nothing it does not need is imported."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent.parent

#: Modules a single run of the FMI engine has no use for: plots (and the campaign code), the
#: cluster, and scipy.signal,
#: .linalg and .optimize, whose results (pole placement, ZOH discretizations, trim) the units read
#: from hsvl1/data/solver_cache.toml.
NOT_NEEDED = ("matplotlib", "distributed", "dask", "scipy.signal", "scipy.stats", "scipy.linalg",
              "scipy.optimize", "cosim.study.montecarlo", "cosim.study.plots")

_CLI = r"""
import json, sys
import cosim.run as cli
status = cli.main(sys.argv[1:])
print(json.dumps({"status": status, "loaded": sorted(m for m in %(mods)r if m in sys.modules)}))
"""

_RUN = r"""
import json, sys
from cosim.study import api
from cosim.engine import fmi
specs, _ = api.plan(["II"], ["augmented"], t_end=0.02)
res = fmi.run(specs[0])      # the run itself, in this process: the FMUs' own imports too
print(json.dumps({"status": res.status,
                  "loaded": sorted(m for m in %(mods)r if m in sys.modules)}))
"""


def _loaded(code: str, *argv: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", code % {"mods": NOT_NEEDED}, *argv], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.usefixtures("real_ssp")
def test_a_plain_single_run_imports_no_plotting_cluster_or_scipy_signal(tmp_path):
    got = _loaded(_CLI, "--scenarios", "I", "--controllers", "augmented", "--no-plots",
                  "--t-end", "0.05", "--out", str(tmp_path / "out"))
    assert got["status"] == 0
    assert got["loaded"] == [], f"cosim/run.py imported {got['loaded']}"
    got = _loaded(_RUN)
    assert got["status"] == "ok"
    assert got["loaded"] == [], f"a run's units imported {got['loaded']}"

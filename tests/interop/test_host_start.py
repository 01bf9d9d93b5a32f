"""What the shipped SSD gives hosts that read it themselves (points 2 and 5).

* libcosim: ``CosimExecution.from_ssp_file(dir)`` *without* ``step_size`` segfaulted inside libcosim
  on an SSD with no algorithm; the SSD's ``DefaultExperiment`` now carries libcosim's OSP
  annotation (``osp:FixedStepAlgorithm baseStepSize="0.01"``), which its SSP parser turns into the
  fixed-step algorithm. The plain call runs in a subprocess, so that a crash fails the test
  instead of killing pytest, and must give the same values as the call with an explicit step.
* The vehicle is the first component of the SSD (hosts that cut the initialization loop before
  the first component, see ``test_hosts_pypi.py``).
"""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from interop_common import ROOT

_SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"
_SSC = "{http://ssp-standard.org/SSP1/SystemStructureCommon}"
_OSP = "{http://opensimulationplatform.com/SSP/OSPAnnotations}"
N_STEPS = 200

_LIBCOSIM = r"""
import os, sys
import numpy as np
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
log_output_level(CosimLogLevel.ERROR)
ssp, n, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
if sys.argv[4] == "plain":
    ex = CosimExecution.from_ssp_file(ssp_path=ssp)
else:
    ex = CosimExecution.from_ssp_file(ssp_path=ssp, step_size=10_000_000)
idx = {s.name.decode(): s.index for s in ex.slave_infos()}
veh = idx["HypersonicVehicle"]
refs = {v.name.decode(): v.reference for v in ex.slave_variables(veh)}
vrs = [refs[n] for n in ("V", "gamma", "q", "alpha")]
obs = CosimObserver.create_last_value()
ex.add_observer(observer=obs)
rows = []
for _ in range(n):
    assert ex.step()
    rows.append(obs.last_real_values(slave_index=veh, variable_references=vrs))
np.savez(out, rows=np.array(rows), time=ex.status().current_time)
sys.stdout.flush()
os._exit(0)
"""


def _ssd_root() -> ET.Element:
    return ET.parse(ROOT / "components" / "HypersonicL1.ssd").getroot()


def test_ssd_lists_the_vehicle_first():
    names = [c.get("name") for c in _ssd_root().iter(f"{_SSD}Component")]
    assert names[0] == "HypersonicVehicle" and len(names) == 6


def test_ssd_step_annotation_equals_the_units_default_step():
    from hsvl1.fmi_adapter import DEFAULT_EXPERIMENT

    exp = _ssd_root().find(f"{_SSD}DefaultExperiment")
    assert exp is not None
    ann = exp.find(f"{_SSD}Annotations/{_SSC}Annotation")
    assert ann is not None and ann.get("type") == "com.opensimulationplatform"
    algo = ann.find(f"{_OSP}Algorithm/{_OSP}FixedStepAlgorithm")
    assert algo is not None
    assert float(algo.get("baseStepSize")) == DEFAULT_EXPERIMENT["stepSize"]


@pytest.fixture(scope="module")
def libcosim_runs(built: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    tmp = tmp_path_factory.mktemp("libcosim_plain")
    unpacked = tmp / "ssp"
    with zipfile.ZipFile(built) as z:
        z.extractall(unpacked)
    procs = {}
    for mode in ("plain", "explicit"):
        out = tmp / f"{mode}.npz"
        procs[mode] = (subprocess.Popen(
            [sys.executable, "-c", _LIBCOSIM, str(unpacked), str(N_STEPS), str(out), mode],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True), out)
    results = {}
    for mode, (proc, out) in procs.items():
        stdout, stderr = proc.communicate(timeout=300)
        results[mode] = (proc.returncode, stdout[-2000:] + stderr[-3000:], out)
    return results


def test_libcosim_plain_from_ssp_file_runs(libcosim_runs):
    """No ``step_size``: libcosim takes 0.01 s from the SSD and steps the system."""
    code, text, out = libcosim_runs["plain"]
    assert code == 0, f"plain from_ssp_file exited {code} (negative: killed by signal)\n{text}"
    data = np.load(out)
    assert int(data["time"]) == N_STEPS * 10_000_000            # ns: the step is 0.01 s
    assert np.all(np.isfinite(data["rows"]))


def test_libcosim_plain_equals_explicit_step(libcosim_runs):
    for mode in ("plain", "explicit"):
        assert libcosim_runs[mode][0] == 0, libcosim_runs[mode][1]
    plain = np.load(libcosim_runs["plain"][2])["rows"]
    explicit = np.load(libcosim_runs["explicit"][2])["rows"]
    assert plain.shape == (N_STEPS, 4)
    assert np.array_equal(plain, explicit)

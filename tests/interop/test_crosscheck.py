"""Replay of the FMI cross-check artefacts ``components/<Model>/<Model>_{in,ref}.csv, _ref.opt``.

Each FMU is simulated again exactly as ``components/make_crosscheck.py`` did (``fmpy.simulate_fmu``,
co-simulation, the ``_ref.opt`` start/stop time and step, inputs from ``_in.csv``), in a fresh
process, and every output is compared with ``_ref.csv``: ``|y - y_ref| <= RelTol * (|y_ref| + 1)``
with ``RelTol = 1e-9`` from the ``.opt`` file. The units are deterministic, so a difference means
the unit's behaviour changed; if that is intended (a new design), regenerate the references with
``python components/make_crosscheck.py`` and commit them.
"""

from __future__ import annotations

import csv
import json

import make_crosscheck as mc  # noqa: E402  (components/ is on pytest's pythonpath)
import numpy as np
import pytest
from interop_common import FMU_DIR, MODELS


def _read(path):
    with path.open() as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def _opt(path):
    return {k: float(v) for k, v in (line.split(",", 1) for line in path.read_text().split())}


@pytest.mark.parametrize("model", MODELS)
def test_crosscheck_files_exist_in_the_layout(model):
    in_csv, ref_csv, ref_opt = mc.paths(model)
    assert ref_csv.exists() and ref_opt.exists(), "run python components/make_crosscheck.py"
    assert in_csv.exists() == (model != "ReferenceGenerator")
    opt = _opt(ref_opt)
    assert set(opt) == {"StartTime", "StopTime", "StepSize", "RelTol"}
    names, data = _read(ref_csv)
    assert names[0] == "time" and np.allclose(data[:, 0], opt["StartTime"] + np.arange(
        len(data)) * opt["StepSize"])
    assert data[-1, 0] == pytest.approx(opt["StopTime"])


@pytest.mark.parametrize("model", MODELS)
def test_crosscheck_replay_matches_reference(built, model, tmp_path):
    in_csv, ref_csv, ref_opt = mc.paths(model)
    out = tmp_path / "replay.json"
    mc.run_simulation(model, FMU_DIR / f"{model}.fmu", in_csv if in_csv.exists() else None, out)
    got = json.loads(out.read_text())
    names, ref = _read(ref_csv)
    assert got["names"] == names
    y = np.array(got["rows"], dtype=float)
    assert y.shape == ref.shape
    tol = _opt(ref_opt)["RelTol"] * (np.abs(ref) + 1.0)
    bad = np.argwhere(~(np.abs(y - ref) <= tol))
    assert bad.size == 0, (
        f"{model}: {len(bad)} values differ from {ref_csv.name}, first {names[bad[0][1]]} at "
        f"t={ref[bad[0][0], 0]}: {y[tuple(bad[0])]!r} vs {ref[tuple(bad[0])]!r} (regenerate with "
        "`python components/make_crosscheck.py` if the change is intended)")

"""The command line: errors give one line and exit 2; a short run through the SSP writes the
files of docs/spec.md, section 6."""

from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.common.files import atomic_write
from cosim.study.results_io import read_timeseries


def _one_line_exit_2(proc):
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    return lines[0]


@pytest.mark.parametrize("args, words", [
    (["--scenarios", "I,VII"], "unknown scenario 'VII'"),
    (["--controllers", "fancy"], "unknown controller 'fancy'"),
    (["--t-end", "soon"], "--t-end"),
    (["--t-end", "1.005"], "not a multiple"),
    (["--scheme", "newton"], "--scheme"),
    (["--bogus"], "unrecognized arguments"),
    (["--workers", "0"], "--workers"),
    (["--monte-carlo", "0"], "--monte-carlo must be >= 1"),
    (["--monte-carlo", "2", "--scenarios", "I,II"], "no random process"),
    (["--set", "HypersonicVehicle.no_such=1"], "no settable variable 'no_such'"),
    (["--set", "Nobody.x=1"], "no component 'Nobody'"),
    (["--set", "HypersonicVehicle.m=heavy"], "not a number"),
    (["--set", "HypersonicVehicle.m"], "Component.variable=value"),
    (["--set", "HypersonicVehicle.aero_uncertainty=2.5"], "Boolean"),
])
def test_bad_options_exit_2_with_one_line(run_cli, real_ssp, args, words):
    line = _one_line_exit_2(run_cli("--ssp", str(real_ssp), "--t-end", "1", *args))
    assert words in line


def test_missing_and_malformed_ssp(run_cli, tmp_path: Path):
    line = _one_line_exit_2(run_cli("--ssp", str(tmp_path / "none.ssp")))
    assert "none.ssp" in line and "no such" in line
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("SystemStructure.ssd", "<ssd:oops")
    assert "malformed XML" in _one_line_exit_2(run_cli("--ssp", str(bad)))
    nofmu = tmp_path / "nofmu.ssp"
    with zipfile.ZipFile(nofmu, "w") as z:
        z.writestr("SystemStructure.ssd",
                   '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/'
                   'SystemStructureDescription" version="1.0" name="x"><ssd:System name="x">'
                   '<ssd:Elements><ssd:Component name="HypersonicVehicle" '
                   'source="resources/HypersonicVehicle.fmu"/></ssd:Elements></ssd:System>'
                   '</ssd:SystemStructureDescription>')
    assert "not found" in _one_line_exit_2(run_cli("--ssp", str(nofmu)))


@pytest.mark.slow
def test_short_run_through_the_ssp_writes_results(run_cli, real_ssp, tmp_path: Path):
    out = tmp_path / "res"
    proc = run_cli("--ssp", str(real_ssp), "--scenarios", "I,V", "--t-end", "2", "--out",
                   str(out), "--workers", "2", "--seed", "7")
    assert proc.returncode == 0, proc.stderr
    # the default matrix: the paper's two configurations, augmented-sat and augmented-robust
    for name in ("I_baseline", "I_augmented", "I_augmented-sat", "I_augmented-robust",
                 "V_baseline", "V_augmented", "V_augmented-sat", "V_augmented-robust"):
        path = out / "timeseries" / f"{name}.csv"
        header = path.read_text().splitlines()[0]
        assert header.startswith('"time","V","V_ref","gamma","gamma_ref"')
        ts = read_timeseries(path)
        for col in ("V", "V_ref", "gamma", "gamma_ref", "theta", "q", "h", "alpha", "Phi",
                    "delta_e", "Phi_c", "delta_e_c"):
            assert col in ts and np.all(np.isfinite(ts[col]))
        assert len(ts["time"]) == 201 and ts["time"][-1] == 2.0
        assert np.allclose(np.diff(ts["time"]), 0.01)
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    # per run: the four tracking metrics of eq. 28 and the six control-activity rows
    assert len(rows) == 8 * 10 and {r["status"] for r in rows} == {"ok"}
    assert {r["verdict"] for r in rows} == {"holds"}
    assert {r["controller"] for r in rows} == {"baseline", "augmented", "augmented-sat",
                                               "augmented-robust"}
    md = (out / "metrics.md").read_text()
    assert "Table 4" in md and "0.773" in md                    # paper value beside ours
    assert "augmented-sat (ours, *beyond the paper*)" in md
    assert "## Beyond the paper: `augmented-sat`" in (out / "README.md").read_text()
    meta = json.loads((out / "run_metadata.json").read_text())
    assert meta["tools"]["fmpy"] == "0.3.32" and len(meta["runs"]) == 8
    aug = next(r for r in meta["runs"] if r["name"] == "I_augmented")
    assert aug["seed"] == 7 and aug["scheme"] == "gauss-seidel" and aug["engine"] == "fmi"
    assert len(aug["fmu_guids"]) == 6 and aug["wall_time_s"] > 0
    figs = sorted(p.name for p in (out / "figures").iterdir())
    assert "fig04_reference.png" in figs and "fig13_V_tracking.png" in figs
    assert "fig06_I_controls.png" in figs
    assert not list(out.rglob("*.tmp"))


def test_atomic_write_replaces_and_leaves_no_temp(tmp_path: Path):
    p = tmp_path / "d" / "f.txt"
    atomic_write(p, "one")
    atomic_write(p, "two")
    assert p.read_text() == "two" and [x.name for x in p.parent.iterdir()] == ["f.txt"]
    assert p.stat().st_mode & 0o044          # readable by others, not mkstemp's 0600


@pytest.mark.slow
def test_ctrl_c_saves_what_finished(real_ssp, tmp_path: Path):
    import signal
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "res"
    proc = subprocess.Popen(
        [sys.executable, str(root / "cosim" / "run.py"), "--ssp", str(real_ssp), "--scenarios",
         "I,II,III", "--t-end", "150", "--out", str(out), "--no-plots", "--workers", "2"],
        cwd=root, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    seen = []
    for line in proc.stderr:                      # wait for the first finished run
        seen.append(line)
        if ": ok" in line or ": unstable" in line:
            break
    proc.send_signal(signal.SIGINT)
    rest = proc.communicate(timeout=120)[1]
    err = "".join(seen) + rest
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted; saved" in err
    done = list((out / "timeseries").glob("*.csv"))
    assert 1 <= len(done) < 6
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert len(rows) == 10 * len(done)  # four tracking metrics, six control-activity rows
    assert json.loads((out / "run_metadata.json").read_text())["interrupted"] is True

"""Helpers of the whole-process benchmark (benchmarks/whole_process.py)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _load(name: str):
    path = ROOT / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"hsvl1_bench_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_benchmark_phase_table_and_spread():
    """The whole-process report helpers of benchmarks/whole_process.py."""
    wp = _load("whole_process")
    assert wp.median_spread([3.0, 1.0, 2.0, 10.0, 4.0]) == (3.0, 1.0, 10.0)
    phases = {k: 0.5 for k, _ in wp.PHASE_ROWS}
    rows = wp.phase_table({"fmi": phases}, {"fmi": 2.0})
    assert rows[-2] == f"| **sum of the phases** | {0.5 * len(wp.PHASE_ROWS):.3f} |"
    assert rows[-1].endswith("| 2.000 |")
    cmd = wp.campaign_command("direct", Path("/tmp/x"), 50)
    assert cmd[2:6] == ["--monte-carlo", "50", "--scenarios", "II,III,IV,VI"]
    assert "--workers" in cmd and cmd[-2:] == ["--engine", "direct"]
    assert "--no-plots" in wp.cli_command("fmi", Path("/tmp/x"))
    assert "--engine" not in wp.cli_command("fmi", Path("/tmp/x"))


def test_a_failing_timed_process_is_reported_with_its_stderr():
    wp = _load("whole_process")
    with pytest.raises(RuntimeError, match=r"probe failed \(exit 3\):\nboom"):
        wp._timed_process([sys.executable, "-c", "import sys; sys.stderr.write('boom'); "
                           "sys.exit(3)"], "probe", 60)


def test_benchmark_refuses_a_bad_repeat(real_ssp, capsys):
    bench = _load("run_benchmarks")
    assert bench.main(["--repeat", "0"]) == 2
    assert "--repeat, --campaign-seeds and --vi-runs must be >= 1" in capsys.readouterr().err
    assert bench.main(["--vi-runs", "0"]) == 2
    assert "--vi-runs must be >= 1" in capsys.readouterr().err

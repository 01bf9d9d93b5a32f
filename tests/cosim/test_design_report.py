"""The design report of the report layer (:mod:`cosim.study.design_report`): computed, byte-stable,
and its closed-loop section read from the output directory's files (never pasted)."""

from __future__ import annotations

import ast
import csv
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.study.design_report import design_report_text, format_eigenvalues, write_design_report

ROOT = Path(__file__).resolve().parents[2]


def test_numerically_zero_parts_print_as_zero_and_sort_stably():
    a = format_eigenvalues([1.702, 9.682e-16, -0.231 + 20.14j, -0.231 - 20.14j, -3e-17 + 5j])
    b = format_eigenvalues([1.702, -1.145e-15, -0.231 - 20.14j, -0.231 + 20.14j, 2e-16 + 5j])
    assert a == b == ["1.702", "0 + 5j", "0", "-0.231 + 20.14j", "-0.231 - 20.14j"]
    assert format_eigenvalues([-0.0, 1.0, -1e-12]) == ["1", "0", "0"]  # no "-0"
    assert format_eigenvalues([-1e-3, 2.0]) == ["2", "-0.001"]  # small but not negligible


def _metrics(out: Path, v_linf: float, status: str = "ok", t_unstable: str = "") -> None:
    with (out / "metrics.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scenario", "controller", "variable", "metric", "value", "status",
                    "t_unstable"])
        for var, metric, value in (("V", "Linf", v_linf), ("V", "L2", 18.25), ("gamma", "Linf",
                                   0.04), ("gamma", "L2", 0.15)):
            w.writerow(["VI", "augmented", var, metric, value, status, t_unstable])


@pytest.fixture(scope="module")
def empty_report(tmp_path_factory) -> str:
    return design_report_text(tmp_path_factory.mktemp("empty"))


def test_closed_loop_section_comes_from_the_directory(tmp_path, empty_report):
    assert "No `metrics.csv` in this directory." in empty_report
    assert "No Monte-Carlo campaign" in empty_report
    _metrics(tmp_path, 3.30712)
    text = design_report_text(tmp_path)
    assert "| VI | augmented | ok |  | 3.307 | 0.04 | 18.25 | 0.15 |" in text
    _metrics(tmp_path, 3.639, "unstable", "250.5")
    assert "| VI | augmented | unstable | 250.5 | 3.639 | 0.04 | 18.25 | 0.15 |" in \
        design_report_text(tmp_path)
    # sections 1-4 do not depend on the directory
    assert text.split("## 5.")[0] == empty_report.split("## 5.")[0]


def test_campaign_summary_counts_the_runs(tmp_path):
    (tmp_path / "montecarlo").mkdir()
    with (tmp_path / "montecarlo" / "runs.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["seed", "scenario", "controller", "V_Linf", "status", "t_unstable"])
        w.writerow([2, "VI", "augmented", 3.0, "unstable", "228.83"])
        w.writerow([1, "VI", "augmented", 3.0, "ok", ""])
        w.writerow([10, "VI", "augmented", 3.0, "unstable", "202.40"])
    text = design_report_text(tmp_path)
    assert ("| VI | augmented | 3 | 1 | 66.7 % [20.8 .. 93.9 %] | not tested | 0 | 2: unstable at "
            "228.83, 10: unstable at 202.40 |") in text  # a campaign from before the authority test


def test_report_is_byte_stable_and_written(tmp_path, empty_report):
    path = write_design_report(tmp_path / "out")
    assert path == tmp_path / "out" / "design.md"
    assert path.read_bytes() == empty_report.encode("utf-8")
    assert write_design_report(tmp_path / "out").read_bytes() == path.read_bytes()


def test_report_computes_the_design_numbers(empty_report):
    """Sections 1-4 follow the design module: gains, poles and the L1-norm table."""
    from hsvl1 import design
    from hsvl1.l1_norm import evaluate_design

    assert "| pitch rate | q | delta_e_a | M_delta_e = " in empty_report
    assert "Open-loop: 1.702, 0, " in empty_report  # the numerically zero root (altitude)
    assert f"| {design.PITCH['A_m']} | {design.PITCH['k']} |" in empty_report
    for r in evaluate_design():
        assert f"| {r.name} | [{r.a_range[0]:.4g}, {r.a_range[1]:.4g}] |" in empty_report
    assert "e-16" not in empty_report and "e-15" not in empty_report


def test_a_hard_linked_previous_report_is_replaced_not_written_through(tmp_path):
    old = tmp_path / "old"
    old.mkdir()
    (old / "design.md").write_text("previous batch\n")
    new = tmp_path / "stage"
    new.mkdir()
    (new / "design.md").hardlink_to(old / "design.md")
    write_design_report(new)
    assert (old / "design.md").read_text() == "previous batch\n"
    assert (new / "design.md").read_text().startswith("# Design report")
    assert sorted(p.name for p in new.iterdir()) == ["design.md"]  # no temporary file left
    assert (new / "design.md").stat().st_mode & 0o777 == 0o644


def test_command_line_writes_into_the_given_directory(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "cosim.study.design_report", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and (tmp_path / "design.md").is_file(), proc.stderr
    bad = subprocess.run([sys.executable, "-m", "cosim.study.design_report", "--nope"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.strip().startswith("usage:")


def test_design_module_has_no_import_cycle():
    """hsvl1/design.py holds numbers only: no imports of the package, none inside functions."""
    tree = ast.parse((ROOT / "components" / "hsvl1" / "design.py").read_text())
    imports = [n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom)]
    assert all(isinstance(n, ast.ImportFrom) and n.module == "__future__" for n in imports)
    proc = subprocess.run([sys.executable, "-c", "import sys, hsvl1.design; "
                           "print(sorted(m for m in sys.modules if m.startswith('hsvl1.')))"],
                          capture_output=True, text=True, timeout=60)
    # the package itself runs its host check first (hsvl1/__init__.py: hsvl1.host, stdlib only)
    assert proc.stdout.strip() == "['hsvl1.design', 'hsvl1.host']", proc.stdout + proc.stderr


def test_the_fmu_build_does_not_write_the_design_report():
    """build_fmus.py neither imports the report nor names results/ (docstrings aside)."""
    tree = ast.parse((ROOT / "build_fmus.py").read_text())
    modules = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | {
        a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not [m for m in modules if m and "design" in m]
    doc = ast.get_docstring(tree, clean=False)
    strings = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
               and isinstance(n.value, str) and n.value != doc]
    assert not [s for s in strings if "results" in s or "design" in s]

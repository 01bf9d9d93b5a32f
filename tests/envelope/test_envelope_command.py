"""Failure paths of ``cosim/run.py --envelope`` (nothing simulated, one line, exit 2)."""

from __future__ import annotations

import pytest

from cosim.study.envelope import command


@pytest.mark.parametrize("args, message", [
    (["--delay-limit", "-0.1"], "--delay-limit must be"),
    (["--delay-limit", "0.125"], "not a multiple of the step"),
    (["--arity", "0"], "--arity must be >= 1"),
    (["--workers", "0"], "--workers must be >= 1"),
    (["--scenarios", ","], "--scenarios is empty"),
    (["--scenarios", "IX"], "IX"),
    (["--engine", "nope"], "--engine 'nope' is not one of fmi, direct"),  # as the matrix's
    (["--ssp", "no/such.ssp"], "no/such.ssp: no such SSP file"),
])
def test_bad_options_are_one_line_exit_2(build_dir, tmp_path, capsys, args, message):
    status = command.main(["--envelope", "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_a_system_without_a_delay_component_is_refused(build_dir, tmp_path, capsys):
    status = command.main(["--envelope", "--out", str(tmp_path / "o"),
                           "--ssp", str(build_dir / "HypersonicL1.ssp")])
    err = capsys.readouterr().err
    assert status == 2 and "no component with a real parameter 'delay'" in err


def test_run_py_dispatches_envelope(run_cli, tmp_path):
    proc = run_cli("--envelope", "--arity", "0", "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "cosim/run.py --envelope: error: --arity" in proc.stderr


def test_envelope_sources_name_no_model():
    """As tests/cosim/test_open_system.py for cosim/*.py: model names come from data."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent.parent
    models = sorted(p.parent.name for p in (root / "components").glob("*/unit.toml"))
    pattern = re.compile(r"\b(" + "|".join(models) + r")\b")
    hits = [f"{p.name}:{i}" for p in sorted((root / "cosim" / "study" / "envelope").glob("*.py"))
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert len(models) >= 7 and hits == []

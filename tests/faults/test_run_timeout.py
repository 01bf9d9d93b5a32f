"""Fault injection: a unit that hangs (cosim/README.md, "How a run is executed", time limit).

A copy of the project's SSP whose ``L1Pitch`` never returns from ``fmi2DoStep`` from a given time
on (its block sleeps in an endless loop, as a deadlock in a host library would block) must not
block the batch: the run is killed at its wall-clock limit (``--run-timeout``) and recorded as
``error`` "timed out in fmi2DoStep of L1Pitch at t = ...", the other runs finish, the batch
exits 1 with its outcome line, the output directory is consistent and no run process survives.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from harness import (
    assert_clean_exit,
    check_output_dir,
    descendants,
    readme_runs,
    run_cli,
    ssp_with_l1pitch_slave,
    start_cli,
    survivors,
)

#: The limit of the tests [s]: far above a 0.5-s run of the healthy configuration (well under a
#: second on an idle core, a few seconds with the first run's FMU loading on a loaded machine),
#: far below the default.
LIMIT = 20

_HANGING_SLAVE = '''"""L1Pitch with an injected hang (tests/faults/test_run_timeout.py):
never returns from do_step at t >= {t}."""

import time

from hsvl1 import l1_blocks as core
from hsvl1.fmi_adapter import BlockSlave, pin_script_globals

pin_script_globals(globals())


class _Hanging(core.L1Pitch):
    def do_step(self, t, h, u):
        while t >= {t}:  # a deadlock: blocks, without burning the machine's CPU
            time.sleep(0.05)
        return super().do_step(t, h, u)


class L1Pitch(BlockSlave):
    BLOCK = _Hanging
'''


def hanging_ssp(src: Path, dst: Path, hang_time: float) -> Path:
    """Copy the SSP ``src`` to ``dst`` with ``L1Pitch``'s slave script replaced by one whose
    ``do_step`` never returns from ``hang_time`` on (the augmented runs hang there)."""
    return ssp_with_l1pitch_slave(src, dst, _HANGING_SLAVE.format(t=hang_time))


@pytest.fixture(scope="module")
def hanging(real_ssp: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The SSP with an ``L1Pitch`` that hangs in ``fmi2DoStep`` at t = 0.2 s."""
    return hanging_ssp(real_ssp, tmp_path_factory.mktemp("hanging") / "hanging.ssp", 0.2)


def _assert_timed_out(why: str) -> None:
    assert "timed out in fmi2DoStep of L1Pitch at t = 0.20 s" in why, why
    assert f"limit {LIMIT} s" in why, why


def test_a_hanging_run_is_killed_at_its_limit_and_the_batch_goes_on(hanging, tmp_path):
    """Two runs on the local cluster: the baseline finishes, the augmented one (which has the
    hanging L1Pitch) is killed at the limit; the batch is complete with one failed run."""
    out, tmp = tmp_path / "res", tmp_path / "tmp"
    cli = start_cli(["--ssp", hanging, "--scenarios", "I", "--t-end", "0.5", "--no-plots",
                     "--workers", "2", "--run-timeout", str(LIMIT), "--out", out], tmp)
    cli.wait_for(r"^I_baseline: ok", timeout=240)
    procs = descendants(cli.proc.pid)  # the workers and the hanging run's process
    proc = cli.finish(timeout=240)
    line = assert_clean_exit(proc, 1, ["1 of 2 run(s) failed", "I_augmented", "timed out"], tmp)
    _assert_timed_out(line)
    st = check_output_dir(out)
    assert st.runs == {"I_baseline": "ok", "I_augmented": "error"} and st.state == "complete"
    _assert_timed_out(readme_runs((out / "README.md").read_text())["I_augmented"][1])
    _assert_timed_out(next(r["message"] for r in st.meta["runs"] if r["name"] == "I_augmented"))
    assert st.meta["options"]["run_timeout"] == LIMIT
    assert not survivors(procs), "a worker or run process outlived the batch"


def test_a_hanging_single_run_in_process(hanging, tmp_path):
    """One run (forked from the batch process itself): killed at the limit, exit 1."""
    out, tmp = tmp_path / "res", tmp_path / "tmp"
    proc = run_cli(["--ssp", hanging, "--scenarios", "I", "--controllers", "augmented",
                    "--t-end", "0.5", "--no-plots", "--run-timeout", str(LIMIT), "--out", out],
                   tmp)
    line = assert_clean_exit(proc, 1, ["1 of 1 run(s) failed", "I_augmented"], tmp)
    _assert_timed_out(line)
    assert check_output_dir(out).runs == {"I_augmented": "error"}


@pytest.mark.parametrize("value", ["0", "-5", "nan", "inf", "soon", ""])
def test_run_timeout_must_be_a_positive_number(value, tmp_path):
    out = tmp_path / "res"
    proc = run_cli(["--scenarios", "I", "--t-end", "0.5", f"--run-timeout={value}", "--out", out],
                   tmp_path / "tmp")
    why = ("invalid float value" if value in ("soon", "")
           else "must be a finite number of seconds > 0")
    assert_clean_exit(proc, 2, ["--run-timeout", why], tmp_path / "tmp")
    assert not out.exists()

"""A forked child of the local runner makes several runs of a batch one after the other
(cosim.runner.isolation.RUNS_PER_CHILD; cosim/README.md, "Process isolation"): the results are
those of a fresh child per run, a crash or a time-out still ends only the run in hand, and a
child that delivers an error takes no further run."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import cosim.engine.dispatch
from cosim.common.types import ConfigError, RunSpec
from cosim.runner import isolation
from cosim.runner.isolation import LocalRunner


def _specs(ssp: Path, seeds: range, t_end: float = 1.0, **kw) -> list[RunSpec]:
    return [RunSpec(ssp=str(ssp), scenario="VI", controller="augmented", t_end=t_end,
                    engine="direct", seed=s, label=f"VI_seed{s}", **kw) for s in seeds]


@pytest.fixture
def pid_of_each_run(monkeypatch):
    """``dispatch.run_one`` as the children inherit it, recording the child's pid in the
    result's ``info["pid"]``."""
    original = cosim.engine.dispatch.run_one

    def recording(spec, progress=None):
        res = original(spec, progress)
        res.info["pid"] = os.getpid()
        return res

    monkeypatch.setattr(cosim.engine.dispatch, "run_one", recording)


def test_the_number_of_runs_per_child_is_read_and_checked(monkeypatch):
    monkeypatch.delenv(isolation.RUNS_PER_CHILD_ENV, raising=False)
    assert isolation.runs_per_child() == isolation.RUNS_PER_CHILD == 50
    monkeypatch.setenv(isolation.RUNS_PER_CHILD_ENV, " 3 ")
    assert isolation.runs_per_child() == 3
    for bad in ("0", "-2", "two", "1.5"):
        monkeypatch.setenv(isolation.RUNS_PER_CHILD_ENV, bad)
        with pytest.raises(ConfigError, match=rf"HSVL1_RUNS_PER_CHILD='{bad}': expected a whole "
                                              r"number of runs >= 1"):
            isolation.runs_per_child()


def test_a_child_makes_several_runs_with_the_results_of_fresh_children(
        real_ssp, monkeypatch, pid_of_each_run):
    specs = _specs(real_ssp, range(1, 7))
    monkeypatch.setenv(isolation.RUNS_PER_CHILD_ENV, "3")
    reused = LocalRunner(workers=1, progress=False).run(specs)
    monkeypatch.setenv(isolation.RUNS_PER_CHILD_ENV, "1")
    fresh = LocalRunner(workers=1, progress=False).run(specs)
    assert [r.spec.label for r in reused] == [s.label for s in specs]
    assert len({r.info["pid"] for r in reused}) == 2      # 6 runs, 3 per child
    assert len({r.info["pid"] for r in fresh}) == 6
    for a, b in zip(reused, fresh, strict=True):
        assert a.status == b.status == "ok"
        assert a.names == b.names
        assert a.data.tobytes() == b.data.tobytes()       # bit for bit
        assert np.array_equal(a.time, b.time)


def test_a_child_that_delivers_an_error_takes_no_further_run(real_ssp, monkeypatch,
                                                             pid_of_each_run):
    specs = _specs(real_ssp, range(1, 5))
    specs[1] = RunSpec(ssp=str(real_ssp), scenario="VI", controller="augmented", t_end=1.0,
                       engine="direct", seed=2, start_values={"Nobody.x": 1.0}, label="bad")
    monkeypatch.setenv(isolation.RUNS_PER_CHILD_ENV, "10")
    res = LocalRunner(workers=1, progress=False).run(specs)
    assert [r.status for r in res] == ["ok", "error", "ok", "ok"]
    pids = [r.info.get("pid") for r in res]
    assert pids[0] == pids[1] != pids[2] == pids[3]


_CRASHING = """
import os, cosim.engine.dispatch
original = cosim.engine.dispatch.run_one
def crashing(spec, progress=None):
    if spec.label == "VI_seed3":
        os.kill(os.getpid(), 11)          # SIGSEGV, as a unit's native code would
    if spec.label == "VI_seed5":
        os._exit(3)                        # an exit inside a unit
    return original(spec, progress)
cosim.engine.dispatch.run_one = crashing
"""


def test_a_crash_in_a_child_ends_only_the_run_in_hand(real_ssp, monkeypatch):
    namespace: dict = {}
    exec(_CRASHING, namespace)                # replaces dispatch.run_one, as the children inherit
    try:
        monkeypatch.setenv(isolation.RUNS_PER_CHILD_ENV, "10")
        res = LocalRunner(workers=1, progress=False).run(_specs(real_ssp, range(1, 7)))
    finally:
        cosim.engine.dispatch.run_one = namespace["original"]
    assert [r.status for r in res] == ["ok", "ok", "error", "ok", "error", "ok"]
    assert "killed by SIGSEGV" in res[2].message
    assert "exited with status 3 without a result" in res[4].message


_BATCH = """
import sys
from cosim.common.types import RunSpec
from cosim.runner.isolation import LocalRunner
specs = [RunSpec(ssp=sys.argv[1], scenario="I", controller=c, t_end=0.5, engine="direct",
                 seed=s, label=f"{c}_{s}") for s in range(1, 5) for c in ("baseline", "augmented")]
res = LocalRunner(workers=2, progress=False).run(specs)
print(" ".join(r.status for r in res))
"""


def test_two_children_with_several_runs_each_end_with_their_batch(real_ssp, tmp_path):
    """Each child closes the other children's pipe ends it inherited: with one of them held
    open, a child never saw the end of its run pipe and the batch waited for it forever."""
    env = {**os.environ, isolation.RUNS_PER_CHILD_ENV: "4"}
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(_BATCH), str(real_ssp)],
                          capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["ok"] * 8


def test_a_run_past_its_limit_ends_only_itself(real_ssp, tmp_path: Path, monkeypatch):
    block = tmp_path / "hanging_block.py"
    block.write_text(textwrap.dedent("""
        import time
        from hsvl1.l1_blocks import L1Pitch
        class Hanging(L1Pitch):
            def do_step(self, t, h, u):
                while t >= 0.1:
                    time.sleep(0.05)
                return super().do_step(t, h, u)
        """))
    specs = _specs(real_ssp, range(1, 5), run_timeout=20.0)
    specs[1] = RunSpec(ssp=str(real_ssp), scenario="I", controller="augmented", t_end=0.5,
                       engine="direct", blocks={"L1Pitch": f"{block}:Hanging"}, run_timeout=3.0,
                       label="hanging")
    monkeypatch.setenv(isolation.RUNS_PER_CHILD_ENV, "10")
    res = LocalRunner(workers=1, progress=False).run(specs)
    assert [r.status for r in res] == ["ok", "error", "ok", "ok"]
    assert res[1].message.startswith("timed out in do_step of L1Pitch at t = 0.10 s"), \
        res[1].message


def test_a_batch_that_keeps_no_results_hands_each_to_on_result(real_ssp):
    """``keep=False`` (a campaign, which writes each row as it arrives): every result goes to
    ``on_result`` and the runner returns none, so it holds none."""
    specs = _specs(real_ssp, range(1, 4), t_end=0.5)
    seen: list = []
    assert LocalRunner(workers=2, progress=False).run(specs, seen.append, keep=False) == []
    assert sorted(r.spec.label for r in seen) == sorted(s.label for s in specs)
    assert all(r.status == "ok" for r in seen)


def test_fmi_runs_in_one_child_equal_those_of_fresh_children(real_ssp, monkeypatch,
                                                              pid_of_each_run):
    """The FMI engine: a child's later runs reuse its FMU instances through ``fmi2Reset``;
    their time series are those of a fresh child's first run, bit for bit."""
    specs = [RunSpec(ssp=str(real_ssp), scenario=scen, controller="augmented", t_end=1.0,
                     engine="fmi", seed=3, label=f"{scen}_fmi") for scen in ("VI", "I", "V")]
    monkeypatch.setenv(isolation.RUNS_PER_CHILD_ENV, "3")
    reused = LocalRunner(workers=1, progress=False).run(specs)
    monkeypatch.setenv(isolation.RUNS_PER_CHILD_ENV, "1")
    fresh = LocalRunner(workers=1, progress=False).run(specs)
    assert len({r.info["pid"] for r in reused}) == 1
    for a, b in zip(reused, fresh, strict=True):
        assert a.status == b.status == "ok", (a.message, b.message)
        assert a.data.tobytes() == b.data.tobytes()

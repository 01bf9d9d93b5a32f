"""The wall-clock limit of a run and the classification of a lost cluster, in-process
(cosim/README.md, "How a run is executed"; the CLI cases are tests/faults/test_run_timeout.py and
tests/faults/test_cluster_faults.py)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from cosim.common.types import RunSpec
from cosim.runner import isolation
from cosim.runner.cluster import _lost_cluster
from cosim.runner.execution import ClusterLost, batch_error

_HANGING_BLOCK = '''import time

from hsvl1.l1_blocks import L1Pitch


class Hanging(L1Pitch):
    def do_step(self, t, h, u):
        while t >= 0.1:  # never returns, as a deadlock would
            time.sleep(0.05)
        return super().do_step(t, h, u)
'''


def test_default_limit_follows_the_horizon():
    spec = RunSpec(ssp="x.ssp", scenario="I", controller="baseline")
    assert isolation.run_time_limit(spec) == pytest.approx(600.0)  # 30 000 steps
    short = RunSpec(ssp="x.ssp", scenario="I", controller="baseline", t_end=1.0)
    assert isolation.run_time_limit(short) == isolation.RUN_TIMEOUT_FLOOR
    given = RunSpec(ssp="x.ssp", scenario="I", controller="baseline", run_timeout=2.5)
    assert isolation.run_time_limit(given) == 2.5


def test_a_hanging_block_of_the_direct_engine_is_killed_at_the_limit(real_ssp, tmp_path: Path):
    block = tmp_path / "hanging_block.py"
    block.write_text(_HANGING_BLOCK)
    spec = RunSpec(ssp=str(real_ssp), scenario="I", controller="augmented", t_end=0.5,
                   engine="direct", blocks={"L1Pitch": f"{block}:Hanging"}, run_timeout=5.0)
    t0 = time.monotonic()
    res = isolation.run_isolated(spec)
    assert time.monotonic() - t0 < 60
    assert res.status == "error"
    assert res.message.startswith("timed out in do_step of L1Pitch at t = 0.10 s"), res.message
    assert "limit 5 s" in res.message


def test_a_cancelled_future_of_a_lost_scheduler_is_the_batchs_error():
    from distributed.client import FutureCancelledError

    class Client:
        status = "running"

    lost = _lost_cluster(FutureCancelledError("k", "scheduler-connection-lost"), Client(),
                         "tcp://127.0.0.1:1")
    assert isinstance(lost, ClusterLost)
    assert batch_error(lost) == "lost the connection to the dask scheduler tcp://127.0.0.1:1"
    assert _lost_cluster(RuntimeError("the unit failed"), Client(), "x") is None
    assert _lost_cluster(FutureCancelledError("k", "cancelled by the user"), Client(), "x") is None
    Client.status = "connecting"
    assert _lost_cluster(OSError("comm closed"), Client(), "x") is not None
    assert _lost_cluster(FutureCancelledError("k", "unknown"), Client(), "x") is not None
    assert batch_error(RuntimeError("a\nb")) == "RuntimeError: a"

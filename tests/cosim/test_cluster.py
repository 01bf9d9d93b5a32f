"""A real cluster started from the command line (cosim/README.md "Real clusters").

The scheduler runs as its own process with the project made unimportable (``python -I`` from a
temporary directory, and ``cosim``/``hsvl1`` blocked in ``sys.modules``): it has dask and nothing
else. The workers are the stock ``dask worker ADDRESS`` of the project's venv, started outside the
repository with no ``PYTHONPATH``: they rely on the install alone. Results through that cluster
must be byte-identical to a local run. Workers that cannot import the project give one clean
error per run and exit status 1.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # a dask scheduler and stock workers per test

ROOT = Path(__file__).resolve().parents[2]
#: Runs ``dask <command>`` with the project unimportable (``import cosim`` raises ImportError).
_BLOCKED = ("import sys; sys.modules.update(cosim=None, hsvl1=None); "
            "from dask.cli import run_cli; sys.argv = ['dask'] + sys.argv[1:]; run_cli()")


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["DASK_DISTRIBUTED__WORKER__DAEMON"] = "False"
    return env


def _dask(args: list[str], cwd: Path, blocked: bool, log: Path) -> subprocess.Popen:
    cmd = ([sys.executable, "-I", "-c", _BLOCKED] if blocked
           else [str(Path(sys.executable).with_name("dask"))]) + args
    return subprocess.Popen(cmd, cwd=cwd, env=_env(), stdout=log.open("wb"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
    for p in reversed(procs):
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _start_cluster(tmp: Path, workers_blocked: bool, n_workers: int = 2
                   ) -> tuple[str, list[subprocess.Popen]]:
    sched_file = tmp / "scheduler.json"
    procs = [_dask(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                    "--scheduler-file", str(sched_file)], tmp, True, tmp / "scheduler.log")]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists():
            if time.monotonic() > deadline or procs[0].poll() is not None:
                raise RuntimeError("scheduler did not start:\n"
                                   + (tmp / "scheduler.log").read_text())
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for i in range(n_workers):
            # a blocked worker runs without a nanny: the nanny would start it in a fresh,
            # unblocked interpreter
            extra = ["--no-nanny"] if workers_blocked else ["--nworkers", "1"]
            procs.append(_dask(["worker", address, "--nthreads", "1", "--no-dashboard",
                                "--name", f"w{i}", *extra], tmp, workers_blocked,
                               tmp / f"worker{i}.log"))
        _wait_workers(address, n_workers, tmp)
    except BaseException:
        _stop(procs)
        raise
    return address, procs


def _wait_workers(address: str, n: int, tmp: Path) -> None:
    from distributed import Client

    with Client(address, timeout="30s") as c:
        c.wait_for_workers(n, timeout=90)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """Address of a stock scheduler (project unimportable) with two workers (project installed)."""
    tmp = tmp_path_factory.mktemp("cluster")
    address, procs = _start_cluster(tmp, workers_blocked=False)
    yield address
    _stop(procs)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "cosim" / "run.py"), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def _files(out: Path) -> dict[str, bytes]:
    files = {p.relative_to(out).as_posix(): p.read_bytes()
             for p in sorted((out / "timeseries").glob("*.csv"))}
    files["metrics.csv"] = (out / "metrics.csv").read_bytes()
    return files


def test_scheduler_alone_cannot_import_the_project(tmp_path: Path):
    """The blocker used for the scheduler really hides the project (else the test proves
    nothing)."""
    proc = subprocess.run([sys.executable, "-I", "-c",
                           "import sys; sys.modules.update(cosim=None, hsvl1=None)\n"
                           "try:\n    import cosim\nexcept ImportError:\n    print('blocked')\n"
                           "import distributed; print('dask ok')"],
                          cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=60)
    assert proc.stdout.splitlines() == ["blocked", "dask ok"], proc.stderr


def test_stock_cluster_gives_byte_identical_results(cluster: str, tmp_path: Path):
    common = ["--scenarios", "I,II", "--controllers", "baseline,augmented", "--t-end", "1",
              "--no-plots"]
    remote = _cli(*common, "--scheduler", cluster, "--out", str(tmp_path / "remote"))
    assert remote.returncode == 0, remote.stderr[-3000:]
    assert "Traceback" not in remote.stderr
    local = _cli(*common, "--workers", "1", "--out", str(tmp_path / "local"))
    assert local.returncode == 0, local.stderr[-3000:]
    a, b = _files(tmp_path / "remote"), _files(tmp_path / "local")
    assert sorted(a) == sorted(b) and len(a) == 5
    for name in a:
        assert a[name] == b[name], name


def test_workers_without_the_project_give_a_clean_error_per_run(tmp_path: Path):
    address, procs = _start_cluster(tmp_path, workers_blocked=True, n_workers=1)
    try:
        proc = _cli("--scenarios", "I", "--controllers", "baseline,augmented", "--t-end",
                    "0.05", "--no-plots", "--scheduler", address, "--out", str(tmp_path / "o"))
    finally:
        _stop(procs)
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.replace("\r", "\n").splitlines()
    for run in ("I_baseline", "I_augmented"):
        hits = [ln for ln in lines if ln.startswith(f"{run}: error")]
        assert hits and "cannot import 'cosim'" in hits[0], proc.stderr[-3000:]


def test_a_local_cluster_beside_another_one_starts_without_warning(real_ssp):
    """Two batches at once (or any program on port 8787): the second cluster's scheduler takes
    another port; the user sees no 'Perhaps you already have a cluster running?' warning."""
    import socket
    import warnings

    from cosim.runner.execution import execute
    from cosim.study import api

    holder = socket.socket()
    try:
        holder.bind(("", 8787))
        holder.listen()
    except OSError:  # someone else holds it: the condition under test holds anyway
        pass
    specs, _ = api.plan(["I"], ["baseline", "augmented"], t_end=0.02, ssp=real_ssp,
                        engine="direct")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            results = execute(specs, workers=2, progress=False)
    finally:
        holder.close()
    assert [r.status for r in results] == ["ok", "ok"]
    assert not [w for w in caught if "already in use" in str(w.message)]


def test_a_worker_address_is_not_taken_for_the_scheduler(cluster: str, tmp_path: Path):
    """``--scheduler`` given a dask worker's address: refused up front (exit 2, one line) by
    dask's ``identity`` call (cosim/README.md, "Validation")."""
    from distributed import Client

    with Client(cluster, timeout="30s") as c:
        worker = next(iter(c.scheduler_info()["workers"]))
    proc = _cli("--scenarios", "I", "--t-end", "0.05", "--scheduler", worker,
                "--out", str(tmp_path / "o"))
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        f"cosim/run.py: error: --scheduler {worker}: {worker.split('://')[1]} is a dask "
        "Worker, not a scheduler")
    assert not (tmp_path / "o").exists()


def test_dashboard_on_request_and_the_connection_timed(cluster: str, tmp_path: Path):
    """``--dashboard``: the dashboard's address (this scheduler serves none: it says so); the
    connection to the scheduler is a timed phase line; ``--quiet`` keeps the asked-for line."""
    proc = _cli("--scenarios", "I", "--controllers", "augmented", "--t-end", "0.05",
                "--no-plots", "--scheduler", cluster, "--dashboard", "--quiet",
                "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert any(line.startswith("dask dashboard: ") for line in lines), lines
    assert not any("connected to the dask scheduler" in line for line in lines)  # --quiet
    proc = _cli("--scenarios", "I", "--controllers", "augmented", "--t-end", "0.05",
                "--no-plots", "--scheduler", cluster, "--out", str(tmp_path / "p"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert re.search(r"connected to the dask scheduler \S+ in \d+\.\d s", proc.stderr)

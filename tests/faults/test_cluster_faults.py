"""Fault injection: the dask cluster of ``--scheduler`` (cosim/README.md, "Exit codes", "Real
clusters", "Validation").

- A scheduler killed mid-batch is one batch-level error: exit 1, the last line names the lost
  scheduler and says "saved N of M", no traceback, the runs that finished are kept (``state =
  failed`` in ``run_metadata.json``, ``campaign.json`` for ``--monte-carlo``), and the runs that
  never ran or never finished are not written as ``error`` rows.
- An address that accepts TCP but is not a dask scheduler (silent, or another protocol) is
  refused up front, exit 2, within the connect timeout.
- A malformed address is exit 2 with one line.

Clusters are a stock ``dask scheduler`` and one ``dask worker`` of the project's venv on
127.0.0.1 with free ports, as in ``tests/cosim/test_cluster.py``.
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from harness import assert_clean_exit, check_campaign_dir, check_output_dir, run_cli, start_cli

#: The connect timeout of ``--scheduler`` (``cosim.cli.validation.SCHEDULER_CONNECT_TIMEOUT``) [s].
CONNECT_TIMEOUT = 3.0


def _dask(args: list[str], tmp: Path, log: Path) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["DASK_DISTRIBUTED__WORKER__DAEMON"] = "False"
    env["TMPDIR"] = str(tmp)
    return subprocess.Popen([str(Path(sys.executable).with_name("dask")), *args], cwd=tmp,
                            env=env, stdout=log.open("wb"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
    for p in reversed(procs):
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen]]]:
    """``(address, [scheduler, worker])``: a scheduler and one single-threaded worker."""
    tmp = tmp_path / "cluster"
    tmp.mkdir()
    sched_file = tmp / "scheduler.json"
    procs = [_dask(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                    "--scheduler-file", str(sched_file)], tmp, tmp / "scheduler.log")]
    try:
        deadline = time.monotonic() + 90
        while not sched_file.exists():
            assert time.monotonic() < deadline and procs[0].poll() is None, \
                "scheduler did not start:\n" + (tmp / "scheduler.log").read_text()
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(_dask(["worker", address, "--nthreads", "1", "--nworkers", "1",
                            "--no-dashboard", "--name", "w0"], tmp, tmp / "worker.log"))
        from distributed import Client

        with Client(address, timeout="60s") as c:
            c.wait_for_workers(1, timeout=120)
        yield address, procs
    finally:
        _stop(procs)


def _kill_scheduler(procs: list[subprocess.Popen]) -> None:
    procs[0].kill()
    procs[0].wait(timeout=30)


def _saved(line: str, planned: int) -> int:
    m = re.search(rf"saved (\d+) of {planned} ", line)
    assert m, line
    return int(m.group(1))


@pytest.mark.slow
def test_a_scheduler_lost_mid_batch_fails_the_batch_not_its_runs(cluster, tmp_path):
    address, procs = cluster
    out, tmp = tmp_path / "res", tmp_path / "tmp"
    cli = start_cli(["--scenarios", "I,II,III,IV,V,VI", "--t-end", "10", "--no-plots",
                     "--scheduler", address, "--out", out], tmp)
    cli.wait_for(r"^[IV]+_\w+: (ok|unstable)", timeout=240)  # a first run came back
    _kill_scheduler(procs)
    proc = cli.finish(timeout=180)
    line = assert_clean_exit(proc, 1, ["lost the connection to the dask scheduler", address],
                             tmp)
    saved = _saved(line, 12)
    assert 1 <= saved < 12, line
    st = check_output_dir(out)
    assert st.state == "failed" and len(st.runs) == saved
    assert "error" not in st.runs.values(), st.runs  # unfinished runs are not failed runs
    assert "lost the connection to the dask scheduler" in st.meta["batch"]["error"]
    assert "cancelled" not in proc.stderr and "distributed." not in proc.stderr, proc.stderr


@pytest.mark.slow
def test_a_scheduler_lost_mid_campaign_fails_the_campaign(cluster, tmp_path):
    address, procs = cluster
    out, tmp = tmp_path / "res", tmp_path / "tmp"
    cli = start_cli(["--monte-carlo", "6", "--scenarios", "II", "--t-end", "10", "--no-plots",
                     "--scheduler", address, "--out", out], tmp)
    cli.wait_for(r"\b[1-9]\d*/12\b", timeout=240)  # the progress bar counted a first run
    _kill_scheduler(procs)
    proc = cli.finish(timeout=180)
    line = assert_clean_exit(proc, 1, ["lost the connection to the dask scheduler", address,
                                       "Monte-Carlo run(s)"], tmp)
    saved = _saved(line, 12)
    assert 1 <= saved < 12, line
    rows, summary = check_campaign_dir(out)
    assert len(rows) == saved and {r["status"] for r in rows} <= {"ok", "unstable"}, rows
    options = json.loads((out / "montecarlo" / "campaign.json").read_text())["options"]
    assert options["state"] == "failed", options
    assert "lost the connection to the dask scheduler" in options["error"]
    assert "Not the full campaign" in summary
    assert "cancelled" not in proc.stderr and "distributed." not in proc.stderr, proc.stderr


class _FakeServer:
    """A TCP server on 127.0.0.1 that accepts and then stays silent (``reply=b""``) or sends
    ``reply``; records how long each connection stayed open."""

    def __init__(self, reply: bytes = b"") -> None:
        self.reply = reply
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.held: list[float] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._hold, args=(conn,), daemon=True).start()

    def _hold(self, conn: socket.socket) -> None:
        t0 = time.monotonic()
        with conn:
            if self.reply:
                conn.sendall(self.reply)
            conn.settimeout(120)
            try:
                while conn.recv(1 << 16):  # until the client closes
                    pass
            except OSError:
                pass
        self.held.append(time.monotonic() - t0)

    def close(self) -> None:
        self.sock.close()


@pytest.mark.parametrize("reply", [b"", b"HTTP/1.1 400 Bad Request\r\n\r\n" * 4],
                         ids=["silent", "another-protocol"])
def test_an_endpoint_that_is_not_a_dask_scheduler_is_refused(reply, tmp_path):
    server = _FakeServer(reply)
    try:
        out, tmp = tmp_path / "res", tmp_path / "tmp"
        proc = run_cli(["--scenarios", "I", "--t-end", "0.5", "--scheduler", server.address,
                        "--out", out], tmp, timeout=120)
        assert_clean_exit(proc, 2, ["--scheduler", server.address, "is not a dask scheduler"],
                          tmp)
        assert not out.exists()
        # every connection the check opened was given up within the connect timeout
        assert server.held and max(server.held) < CONNECT_TIMEOUT + 5.0, server.held
    finally:
        server.close()


@pytest.mark.parametrize("address", ["tcp://[::1", "tcp://host:notaport", "tcp://:0", "",
                                     "tcp://127.0.0.1:0", "127.0.0.1:65536", "tcp://127.0.0.1"])
def test_a_malformed_scheduler_address_is_refused(address, tmp_path):
    out, tmp = tmp_path / "res", tmp_path / "tmp"
    proc = run_cli(["--scenarios", "I", "--t-end", "0.5", f"--scheduler={address}",
                    "--out", out], tmp, timeout=120)
    assert_clean_exit(proc, 2, ["--scheduler", "expected tcp://HOST:PORT"], tmp)
    assert not out.exists()

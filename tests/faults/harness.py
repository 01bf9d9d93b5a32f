"""Shared harness of the fault-injection tests: run the CLI in a subprocess, check how it ended,
check that the output directory tells the truth.

- :func:`run_cli` / :func:`start_cli`: ``python cosim/run.py ARGS`` from the repository root, with
  a private ``TMPDIR`` (so that :func:`assert_clean_exit` can check that no temporary file leaked).
- :func:`assert_clean_exit`: the documented exit code (0, 1, 2, 130, 143, 129; never a signal), no
  Python traceback, a one-line outcome message (the last line of stderr) that names the cause.
- :func:`descendants` / :func:`survivors`: the processes a CLI started (psutil, else ``/proc``),
  and which of them are still alive after it ended.
- :func:`check_output_dir`: the consistency check of an output directory.
- :func:`faulty_ssp`: a copy of the project's SSP whose ``L1Pitch`` fails at a given time (the block
  raises inside ``fmi2DoStep``), a fault that no up-front validation can catch.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RUN = ROOT / "cosim" / "run.py"
PROG = "cosim/run.py"
#: Documented exit codes: 130, 143 and 129 are ``128 + signum`` of SIGINT, SIGTERM, SIGHUP.
EXIT_CODES = (0, 1, 2, 130, 143, 129)
#: Relative tolerance of metrics recomputed from a time series (written with 12 digits).
RTOL = 1e-7



# -- running the CLI ----------------------------------------------------------------------------

def _env(tmpdir: Path) -> dict[str, str]:
    tmpdir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env["TMPDIR"] = str(tmpdir)
    env.pop("PYTHONPATH", None)  # the CLI must make itself importable
    return env


@dataclass
class Cli:
    """A started CLI process whose stderr is read line by line in a thread."""

    proc: subprocess.Popen
    tmpdir: Path
    lines: queue.Queue[str | None] = field(default_factory=queue.Queue)
    seen: list[str] = field(default_factory=list)

    def _pump(self) -> None:
        buf = ""
        assert self.proc.stderr is not None
        while True:
            ch = self.proc.stderr.read(1)
            if not ch:
                break
            if ch in "\r\n":
                if buf:
                    self.lines.put(buf)
                buf = ""
            else:
                buf += ch
        if buf:
            self.lines.put(buf)
        self.lines.put(None)

    def wait_for(self, pattern: str, timeout: float = 300.0) -> str:
        """Block until a stderr fragment matches ``pattern`` (regex); return it."""
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.01, end - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no {pattern!r} on stderr within {timeout} s; seen: "
                                     + "\n".join(self.seen[-20:])) from None
            if line is None:
                raise AssertionError(f"process ended before {pattern!r}; stderr:\n"
                                     + "\n".join(self.seen[-20:]))
            self.seen.append(line)
            if rx.search(line):
                return line

    def interrupt(self) -> None:
        """Send SIGINT (what Ctrl-C sends) to the CLI process."""
        self.proc.send_signal(signal.SIGINT)

    def send(self, signum: int, group: bool = False) -> None:
        """Send ``signum`` to the CLI process, or (``group``; needs ``start_cli(new_session=True)``)
        to its whole process group, as systemd or a closing terminal do."""
        if group:
            os.killpg(self.proc.pid, signum)
        else:
            self.proc.send_signal(signum)

    def finish(self, timeout: float = 300.0) -> subprocess.CompletedProcess:
        """Wait for the end; the CompletedProcess has the whole stderr (progress fragments as
        lines)."""
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired as err:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"{PROG} did not end within {timeout} s") from err
        while True:
            line = self.lines.get(timeout=30)
            if line is None:
                break
            self.seen.append(line)
        return subprocess.CompletedProcess(self.proc.args, self.proc.returncode, "",
                                           "\n".join(self.seen) + "\n")


def _paper_pair(args: Sequence[str]) -> list[str]:
    """``args`` as strings, with ``--controllers baseline,augmented`` when none is given: these
    tests count the runs of a batch, written for the paper's two configurations (the default
    matrix also has ``augmented-sat``)."""
    out = [str(a) for a in args]
    if "--controllers" not in out and "--envelope" not in out:
        out += ["--controllers", "baseline,augmented"]
    return out


def start_cli(args: Sequence[str], tmpdir: Path, new_session: bool = False) -> Cli:
    """Start ``cosim/run.py ARGS`` (stdout discarded) with ``TMPDIR=tmpdir`` (``new_session``: in
    a process group of its own, for :meth:`Cli.send` to the group)."""
    # --progress: the bars on this pipe are what the tests wait for (off a terminal they are off
    # by default, cosim/runner/progress.py)
    full = _paper_pair(args)
    full += [] if "--no-progress" in full else ["--progress"]
    proc = subprocess.Popen([sys.executable, str(RUN), *full], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=_env(tmpdir), start_new_session=new_session)
    cli = Cli(proc, tmpdir)
    threading.Thread(target=cli._pump, daemon=True).start()
    return cli


def run_cli(args: Sequence[str], tmpdir: Path,
            timeout: float = 600.0) -> subprocess.CompletedProcess:
    """Run ``cosim/run.py ARGS`` to the end with ``TMPDIR=tmpdir``."""
    try:
        return subprocess.run([sys.executable, str(RUN), *_paper_pair(args)], cwd=ROOT,
                              capture_output=True, text=True, timeout=timeout, env=_env(tmpdir))
    except subprocess.TimeoutExpired as exc:
        raise AssertionError(f"{PROG} {' '.join(map(str, args))} did not end within {timeout} s"
                             ) from exc


# -- processes a CLI started ------------------------------------------------------------------

def _proc_children() -> dict[int, list[int]]:
    """``{ppid: [pid, ...]}`` of every process, from ``/proc`` (no psutil)."""
    tree: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        tree.setdefault(int(fields[1]), []).append(int(entry.name))
    return tree


def _proc_start(pid: int) -> str | None:
    """Start time and state of ``pid`` from ``/proc`` (None: gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2:].split()
    return None if fields[0] in ("Z", "X") else fields[19]


def descendants(pid: int) -> list[tuple[int, str]]:
    """Every process below ``pid`` now (children, their children, ...) as ``(pid, start)``, with
    psutil when it is installed, else from ``/proc`` (the start time guards against pid reuse)."""
    try:
        import psutil
    except ImportError:
        psutil = None
    if psutil is not None:
        try:
            kids = psutil.Process(pid).children(recursive=True)
        except psutil.NoSuchProcess:
            return []
        return [(k.pid, str(k.create_time())) for k in kids]
    tree, found, todo = _proc_children(), [], [pid]
    while todo:
        for kid in tree.get(todo.pop(), []):
            start = _proc_start(kid)
            if start is not None:
                found.append((kid, start))
                todo.append(kid)
    return found


def _alive(pid: int, start: str) -> bool:
    try:
        import psutil
    except ImportError:
        return _proc_start(pid) == start
    try:
        p = psutil.Process(pid)
        return str(p.create_time()) == start and p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def survivors(procs: Iterable[tuple[int, str]], timeout: float = 30.0) -> list[int]:
    """The pids of ``procs`` (from :func:`descendants`) still alive after up to ``timeout`` s."""
    end = time.monotonic() + timeout
    alive = list(procs)
    while alive and time.monotonic() < end:
        alive = [p for p in alive if _alive(*p)]
        if alive:
            time.sleep(0.2)
    return [pid for pid, _start in alive]


def outcome_line(stderr: str) -> str:
    """The last non-empty line of stderr (progress fragments split at carriage returns)."""
    lines = [ln.strip() for ln in re.split(r"[\r\n]", stderr) if ln.strip()]
    return lines[-1] if lines else ""


def assert_clean_exit(proc: subprocess.CompletedProcess, code: int,
                      words: Iterable[str] = (), tmpdir: Path | None = None) -> str:
    """Check the documented ending; return the outcome line.

    - exit status ``code`` (one of :data:`EXIT_CODES`), in particular not killed by a signal;
    - no ``Traceback`` on stderr;
    - the last stderr line is one line naming the cause: it contains every one of ``words``
      and, for a non-zero status, starts with ``cosim/run.py:``;
    - with ``tmpdir``: the private temporary directory is empty (nothing leaked).
    """
    assert code in EXIT_CODES
    err = proc.stderr
    assert proc.returncode >= 0, f"killed by signal {-proc.returncode}:\n{err[-3000:]}"
    assert proc.returncode == code, f"exit {proc.returncode}, expected {code}:\n{err[-3000:]}"
    assert "Traceback" not in err, err[-5000:]
    line = outcome_line(err)
    if code:
        assert line.startswith(f"{PROG}: "), f"outcome line {line!r}:\n{err[-3000:]}"
    for w in words:
        assert w in line, f"{w!r} not in the outcome line {line!r}"
    if tmpdir is not None:
        left = sorted(str(p.relative_to(tmpdir)) for p in tmpdir.iterdir())
        assert not left, f"temporary files left in TMPDIR: {left}"
    return line


#: Files of other commands put into the earlier batch's directory (``conftest.previous``); a batch
#: must keep them.
KEPT = {"performance.md": "# Performance\n\nwritten by `make bench`\n",
        "design.md": "# Design\n\nwritten by the design command\n"}


def kept_digests() -> dict[str, str]:
    """sha256 of the files of other commands in :data:`KEPT`."""
    return {n: hashlib.sha256(t.encode()).hexdigest() for n, t in KEPT.items()}


# -- the consistency check --------------------------------------------------------------------

def tree_digest(path: Path) -> dict[str, str]:
    """``{relative path: sha256}`` of every file under ``path`` (to prove it was not touched)."""
    return {str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(path.rglob("*")) if p.is_file()}


def readme_runs(text: str) -> dict[str, tuple[str, str]]:
    """``{run: (status, reason)}`` from the README's "This batch" table."""
    m = re.search(r"^## This batch\n(?:.*\n)*?\| Run \| Status \|[^\n]*\n\|---[^\n]*\n"
                  r"((?:\|[^\n]*\n)*)", text, re.M)
    assert m, "README.md has no 'This batch' run table"
    runs = {}
    for ln in m.group(1).splitlines():
        cells = [c.strip() for c in ln.strip().strip("|").split("|")]
        runs[cells[0]] = (cells[1], cells[-1])
    return runs


@dataclass
class OutputState:
    """What :func:`check_output_dir` found."""

    runs: dict[str, str]
    state: str
    batch_id: str
    t_end: float
    meta: dict


def check_output_dir(out: Path, *, kept: dict[str, str] | None = None) -> OutputState:
    """The consistency check of a matrix batch's output directory.

    - no lock, staging directory or ``*.tmp`` file is left beside or in ``out``;
    - ``run_metadata.json``, ``metrics.csv`` and the README's "This batch" table list the same
      runs with the same status; every run has its four metric rows;
    - ``timeseries/`` holds exactly the files the metadata names, every ok/unstable run has one,
      each spans the batch's horizon (ok) or ends at the stop (unstable);
    - the metrics recomputed from each time series (:mod:`cosim.study.metrics`) agree with
      ``metrics.csv``; the rows of failed runs are NaN with status ``error`` and the README
      gives their reason;
    - ``figures/`` holds exactly the figures of the scenarios present (or is absent when the
      batch says it wrote none);
    - the README's batch id is the metadata's (README and data of one batch);
    - with ``kept``: files of other commands are still there, unchanged (``{name: sha256}``).
    """
    from cosim.study.metrics import VARIABLES, e_l2, e_linf
    from cosim.study.plots import expected_figures
    from cosim.study.results_io import read_timeseries

    out = Path(out)
    parent = out.parent
    leftovers = [p.name for p in parent.iterdir()
                 if p.name.startswith(f".{out.name}.staging-") or p.name == f".{out.name}.lock"]
    assert not leftovers, f"left beside {out}: {leftovers}"
    assert not list(out.rglob("*.tmp")), "temporary files left in the output directory"
    meta = json.loads((out / "run_metadata.json").read_text())
    batch = meta["batch"]
    runs = {r["name"]: r for r in meta["runs"]}
    assert len(runs) == len(meta["runs"]), "a run is listed twice"
    assert batch["runs_finished"] == len(runs)
    if batch["state"] == "complete":
        assert len(runs) == batch["runs_planned"]
    else:
        assert len(runs) <= batch["runs_planned"]
    t_end = float(meta["options"]["t_end"])
    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    by_run: dict[str, list[dict[str, str]]] = {}
    for r in rows:
        by_run.setdefault(f"{r['scenario']}_{r['controller']}", []).append(r)
    assert set(by_run) == set(runs), (sorted(by_run), sorted(runs))
    ts_dir = out / "timeseries"
    files = {f"timeseries/{p.name}" for p in ts_dir.iterdir()} if ts_dir.is_dir() else set()
    named = {r["timeseries"] for r in runs.values() if r["timeseries"]}
    assert files == named, (sorted(files), sorted(named))
    readme = (out / "README.md").read_text()
    assert f"Batch `{batch['id']}`" in readme, "README is not this batch's"
    listed = readme_runs(readme)
    assert {n: st for n, (st, _why) in listed.items()} == \
        {n: r["status"] for n, r in runs.items()}, (listed, sorted(runs))
    for name, run in runs.items():
        mrows = by_run[name]
        # four tracking rows (eq. 28); a run that finished also has six control-activity rows
        want = 4 if run["status"] == "error" else 10
        assert len(mrows) == want and {m["status"] for m in mrows} == {run["status"]}, name
        if run["status"] != "error":
            assert len({m["verdict"] for m in mrows}) == 1 and mrows[0]["verdict"], name
        if run["status"] == "error":
            assert all(math.isnan(float(m["value"])) for m in mrows), name
            assert run["message"] and listed[name][1], f"{name}: no reason given"
            continue
        assert run["timeseries"], f"{name} is {run['status']} but has no time series"
        ts = read_timeseries(out / run["timeseries"])
        t = ts["time"]
        if run["status"] == "ok":
            assert abs(t[-1] - t_end) < 1e-9, f"{name}: time series ends at {t[-1]}, not {t_end}"
        else:
            assert abs(t[-1] - float(mrows[0]["t_unstable"])) < 0.011, name
        for var, ref, scale, _unit in VARIABLES:
            err = (ts[var] - ts[ref]) * scale
            for metric, value in (("Linf", e_linf(err)), ("L2", e_l2(t, err))):
                row = next(m for m in mrows if m["variable"] == var and m["metric"] == metric)
                got = float(row["value"])
                assert math.isclose(got, value, rel_tol=RTOL, abs_tol=1e-9), \
                    f"{name} {var} {metric}: metrics.csv {got} != {value} from the time series"
    fig_dir = out / "figures"
    usable = sorted({r["scenario"] for r in runs.values()
                     if r["status"] in ("ok", "unstable") and r["timeseries"]})
    if fig_dir.exists():
        assert {p.name for p in fig_dir.iterdir()} == expected_figures(usable)
        assert batch["figures"].endswith("written") and "not" not in batch["figures"]
    else:
        assert batch["figures"].startswith(("not written", "none"))
    for name, digest in (kept or {}).items():
        assert (out / name).is_file(), f"{name} of another command was not kept"
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest, name
    return OutputState({n: r["status"] for n, r in runs.items()}, batch["state"], batch["id"],
                       t_end, meta)


def check_campaign_dir(out: Path) -> tuple[list[dict[str, str]], str]:
    """Consistency of ``out/montecarlo``: ``campaign.json`` counts = ``runs.csv`` rows, the
    summary's per-group run counts add up to the rows; returns ``(rows, summary text)``."""
    mc = Path(out) / "montecarlo"
    with open(mc / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    doc = json.loads((mc / "campaign.json").read_text())
    assert doc["runs"] == len(rows)
    summary = (mc / "summary.md").read_text()
    counts = [int(n) for n in re.findall(r"^(\d+) runs: ", summary, re.M)]
    assert sum(counts) == len(rows), (counts, len(rows))
    return rows, summary


# -- fault injection ----------------------------------------------------------------------------

_FAULTY_SLAVE = '''"""L1Pitch with an injected fault (tests/faults/harness.py): fails at
t >= {t}."""

from hsvl1 import l1_blocks as core
from hsvl1.fmi_adapter import BlockSlave, pin_script_globals

pin_script_globals(globals())


class _Faulty(core.L1Pitch):
    def do_step(self, t, h, u):
        if t >= {t}:
            raise RuntimeError("injected fault at t >= {t} s")
        return super().do_step(t, h, u)


class L1Pitch(BlockSlave):
    BLOCK = _Faulty
'''


def faulty_ssp(src: Path, dst: Path, fault_time: float = 0.5) -> Path:
    """Copy the SSP ``src`` to ``dst`` with ``L1Pitch``'s slave script replaced by one whose block
    raises in ``do_step`` from ``fault_time`` on (so the augmented runs end in ``error``)."""
    return ssp_with_l1pitch_slave(src, dst, _FAULTY_SLAVE.format(t=fault_time))


def ssp_with_l1pitch_slave(src: Path, dst: Path, slave_text: str) -> Path:
    """Copy the SSP ``src`` to ``dst`` with the slave script of its ``L1Pitch`` FMU replaced by
    ``slave_text`` (a foreign unit built in the test: a fault no up-front check can see)."""
    member = "resources/L1Pitch.fmu"
    with zipfile.ZipFile(src) as ssp:
        buf = io.BytesIO()
        with zipfile.ZipFile(io.BytesIO(ssp.read(member))) as fmu, \
                zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as new:
            script = "resources/" + fmu.read("resources/slavemodule.txt").decode().strip() + ".py"
            for info in fmu.infolist():
                data = fmu.read(info.filename)
                if info.filename == script:
                    data = slave_text.encode()
                new.writestr(info, data)
        with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as out:
            for info in ssp.infolist():
                out.writestr(info, buf.getvalue() if info.filename == member
                             else ssp.read(info.filename))
    return dst


# -- observable states of a starting CLI --------------------------------------------------------

def caught_signals(pid: int) -> set[int] | None:
    """The signals ``pid`` has a handler for (``SigCgt`` of ``/proc/<pid>/status``); None when
    the process is gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    mask = int(next(ln.split()[1] for ln in status.splitlines() if ln.startswith("SigCgt:")), 16)
    return {n for n in range(1, 65) if mask >> (n - 1) & 1}


def _wait_until(proc: subprocess.Popen, what: str, ready, timeout: float) -> None:
    end = time.monotonic() + timeout
    while not ready():
        if proc.poll() is not None:
            raise AssertionError(f"the process ended (exit {proc.returncode}) before {what}")
        if time.monotonic() > end:
            raise AssertionError(f"not {what} within {timeout} s")
        time.sleep(0.002)


def wait_for_handlers(proc: subprocess.Popen,
                      signals: Iterable[int] = (signal.SIGTERM, signal.SIGHUP),
                      timeout: float = 120.0) -> None:
    """Block until ``proc`` catches every one of ``signals`` (``SigCgt``).

    The interpreter catches SIGINT from its own start; SIGTERM and SIGHUP are caught only once
    :func:`cosim.common.signals.install_early` has run (SIGHUP last): the default waits for the
    start-up handler of all three stop signals, the moment a "during start-up" signal can be
    sent without killing the process outright."""
    want = {int(s) for s in signals}
    _wait_until(proc, f"it caught {sorted(want)}",
                lambda: want <= (caught_signals(proc.pid) or set()), timeout)


def wait_for_mapped(proc: subprocess.Popen, fragment: str, timeout: float = 120.0) -> None:
    """Block until a file whose path contains ``fragment`` is mapped into ``proc``
    (``/proc/<pid>/maps``: e.g. the shared library of an extension module being imported)."""
    maps = Path(f"/proc/{proc.pid}/maps")

    def mapped() -> bool:
        try:
            return fragment in maps.read_text()
        except OSError:
            return False

    _wait_until(proc, f"{fragment!r} was mapped", mapped, timeout)

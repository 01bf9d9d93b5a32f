"""Run the system in OpenModelica's OMSimulator (a script for a hand check; imports nothing of the
project, and OMSimulator is not installable from a package registry: docs/hosts.md, "OMSimulator").

Usage::

    python tests/interop/host_omsimulator.py cli    SSP --oms-home DIR --t-end 20 --out run.npz
    python tests/interop/host_omsimulator.py python SSP --oms-home DIR --t-end 20 --out run.npz \\
        [--step H] [--set Component.variable=X ...]

``cli`` runs OMSimulator's command-line program ``DIR/bin/OMSimulator`` on the archive as shipped
(step from the SSD's OMSimulator annotation); ``python`` uses OMSimulator's Python package
(``DIR/lib/x86_64-linux-gnu/OMSimulator``, on ``PYTHONPATH``, loaded with the interpreter that
runs this script, which must also be one the FMUs can run in: numpy importable) with its
defaults, or with ``--step`` and ``--set`` start values. The process needs the environment a C
host needs for PythonFMU units (``eval "$(docs/c-hosts/host-env.sh .venv/bin/python)"``) and
``LD_LIBRARY_PATH`` at OMSimulator's library directory.

OMSimulator's result file has a row per communication point ``t_k`` with the values after the step
that ends there, named ``<model>.<system>.<Component>.<variable>``; the saved ``.npz`` uses the
convention of ``interop_engines.py``: ``time`` is ``t_k = k h`` (``k = 1 .. n``) at the 0.01-s
grid (rows of a finer step in between are dropped) and each ``Component.variable`` array holds the
value after the step that ends at ``t_k``. The script exits with OMSimulator's status (CLI) or 0
once the result is written; the stop time reached is saved as ``t_reached``.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

GRID = 0.01


def _read_result(path: Path, t_end: float) -> dict[str, np.ndarray]:
    """The result CSV at the 0.01-s grid in the interop convention (module docstring)."""
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    t = body[:, 0]
    n = int(round(t_end / GRID))
    grid = np.arange(1, n + 1) * GRID
    keep = [int(np.argmin(np.abs(t - tk))) for tk in grid if tk <= t[-1] + 1e-9]
    out = {"time": grid[:len(keep)], "t_reached": np.array(t[-1])}
    for j, name in enumerate(header[1:], start=1):
        parts = name.split(".")
        out[".".join(parts[-2:])] = body[keep, j]
    return out


def run_cli(oms_home: Path, ssp: Path, t_end: float, work: Path) -> tuple[int, Path]:
    """OMSimulator's command line on the archive as shipped; (exit status, result file)."""
    result = work / "cli.csv"
    proc = subprocess.run([str(oms_home / "bin" / "OMSimulator"), f"--stopTime={t_end!r}",
                           f"--resultFile={result}", str(ssp)], cwd=work,
                          capture_output=True, text=True)
    sys.stderr.write(proc.stdout[-2000:] + proc.stderr[-2000:])
    return proc.returncode, result


def run_python(oms_home: Path, ssp: Path, t_end: float, work: Path, step: float | None,
               sets: dict[str, float]) -> Path:
    """OMSimulator's Python package with its defaults (or ``step``) and start values."""
    try:
        import OMSimulator as oms  # noqa: PLC0415 - on PYTHONPATH only (module docstring)
    except ImportError:
        sys.exit(f"OMSimulator's Python package is not importable: put "
                 f"{oms_home / 'lib' / 'x86_64-linux-gnu'} on PYTHONPATH")

    os.chdir(work)
    model = oms.importFile(str(ssp))
    result = work / "python.csv"
    model.resultFile = str(result)
    model.stopTime = t_end
    if step is not None:
        model.fixedStepSize = step
    model.instantiate()
    for name, value in sets.items():
        model.setReal(f"{model.cref}.{model.cref}.{name}", value)
    model.initialize()
    model.simulate()
    model.terminate()
    model.delete()
    return result


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("cli", "python"))
    ap.add_argument("ssp", type=Path)
    ap.add_argument("--oms-home", type=Path, required=True)
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--step", type=float, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="C.V=X")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    args.out = args.out.resolve()  # the python mode changes directory
    sets = {k: float(v) for k, v in (s.split("=", 1) for s in args.set)}
    work = Path(tempfile.mkdtemp(prefix="hsvl1-oms-"))
    status = 0
    if args.mode == "cli":
        if args.step is not None or sets:
            ap.error("cli runs the archive as shipped: no --step, no --set")
        status, result = run_cli(args.oms_home, args.ssp.resolve(), args.t_end, work)
    else:
        result = run_python(args.oms_home, args.ssp.resolve(), args.t_end, work, args.step, sets)
    data = _read_result(result, args.t_end)
    data["exit_status"] = np.array(status)
    np.savez(args.out, **data)
    print(f"OMSimulator ({args.mode}): reached t = {float(data['t_reached']):g} s, "
          f"{len(data['time'])} rows at the 0.01-s grid, exit {status}")
    return status


if __name__ == "__main__":
    sys.exit(main())

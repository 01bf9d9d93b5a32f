#!/usr/bin/env python3
"""Count abnormal exits of FMI hosts running the project's FMUs, and check their outputs.

Usage (from the project root, after ``make fmus``)::

    .venv/bin/python tests/interop/c_hosts/measure_exits.py --host fmpy --runs 20 [--fmu-dir D]
    .venv/bin/python tests/interop/c_hosts/measure_exits.py --host fmusim --runs 20 --bin-dir DIR
    .venv/bin/python tests/interop/c_hosts/measure_exits.py --host fmucheck --runs 20 --bin-dir DIR

``D`` holds the FMUs (default ``build/fmus``); ``DIR`` holds ``fmusim`` and ``fmuCheck.linux64`` as
built by ``build_fmusim.sh`` and ``build_fmucheck.sh`` of ``docs/c-hosts/`` (docs/hosts.md, "C
hosts"); ``--host-env`` names that folder's ``host-env.sh``. A manual check, not part of
``make test`` (the C hosts are not installable from a registry).

Every run is a fresh host process simulating one unit with the inputs of its cross-check
(``components/<M>/<M>_in.csv``) for ``--stop-time`` seconds at 0.01 s; the heap layout is varied
from run to run (``PYTHONHASHSEED`` and the length of a padding environment variable), because the
PythonFMU 0.7.0 exit defect is heap-layout dependent. A run is abnormal when its exit status is not
0 (a signal counts). The output of each run is compared with ``components/<M>/<M>_ref.csv`` at the
common output times: max |difference| / (range of the signal + 1) over all outputs.
C hosts get the environment printed by ``host-env.sh`` (libpython preloaded, PYTHONHOME, the
venv's site-packages).

Prints one line per unit and a total; ``--json`` writes the numbers.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path.cwd()
BIN = Path("c-hosts-bin")                                         # set by --bin-dir
HOST_ENV = ROOT / "docs" / "c-hosts" / "host-env.sh"              # set by --host-env


def c_host_env(python: str) -> dict[str, str]:
    out = subprocess.run([str(HOST_ENV), python], capture_output=True, text=True, check=True).stdout
    env = {}
    for line in out.splitlines():
        k, v = line.removeprefix("export ").split("=", 1)
        env[k] = v
    return env


def command(host: str, fmu: Path, inp: Path | None, out: Path, stop: float) -> list[str]:
    if host == "fmpy":
        cmd = [str(Path(sys.executable).with_name("fmpy")), "simulate", str(fmu), "--stop-time",
               str(stop), "--output-interval", "0.01", "--output-file", str(out)]
        return cmd + (["--input-file", str(inp)] if inp else [])
    if host == "fmusim":
        cmd = [str(BIN / "fmusim"), "--interface-type", "cs", "--stop-time", str(stop),
               "--output-interval", "0.01", "--output-file", str(out)]
        return cmd + (["--input-file", str(inp)] if inp else []) + [str(fmu)]
    if host == "fmucheck":
        cmd = [str(BIN / "fmuCheck.linux64"), "-k", "cs", "-s", str(stop), "-h", "0.01", "-n", "0",
               "-l", "3", "-o", str(out)]
        return cmd + (["-i", str(inp)] if inp else []) + [str(fmu)]
    raise SystemExit(f"unknown host {host!r}")


def read_csv(path: Path) -> dict[str, list[float]]:
    with path.open() as f:
        text = f.read()
    sep = ";" if text.count(";") > text.count(",") else ","
    rows = [r for r in csv.reader(text.splitlines(), delimiter=sep) if r]
    head = [h.strip().strip('"') for h in rows[0]]
    cols: dict[str, list[float]] = {h: [] for h in head}
    for r in rows[1:]:
        for h, x in zip(head, r, strict=True):
            cols[h].append(float(x))
    return cols


def deviation(out: Path, ref: Path) -> float:
    got, want = read_csv(out), read_csv(ref)
    index = {round(t, 9): i for i, t in enumerate(want["time"])}
    worst = 0.0
    for name, ys in want.items():
        if name == "time" or name not in got:
            continue
        size = max(ys) - min(ys) + 1.0
        for t, y in zip(got["time"], got[name], strict=True):
            i = index.get(round(t, 9))
            if i is not None:
                worst = max(worst, abs(y - ys[i]) / size)
    return worst


def one_run(host: str, model: str, fmu_dir: Path, stop: float, i: int, base_env: dict[str, str],
            tmp: Path) -> tuple[int, float | None, str]:
    comp = ROOT / "components" / model
    inp = comp / f"{model}_in.csv"
    out = tmp / f"{model}_{i}.csv"
    env = dict(base_env, PYTHONHASHSEED=str(i), HSVL1_HEAP_PAD="x" * (17 * i))
    proc = subprocess.run(command(host, fmu_dir / f"{model}.fmu", inp if inp.exists() else None,
                                  out, stop), env=env, capture_output=True, text=True, cwd=tmp,
                          timeout=300)
    dev = deviation(out, comp / f"{model}_ref.csv") if out.exists() and out.stat().st_size else None
    tail = (proc.stderr.strip().splitlines() or [""])[-1][:120]
    return proc.returncode, dev, tail


def main() -> int:
    global BIN, HOST_ENV
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--host", required=True, choices=("fmpy", "fmusim", "fmucheck"))
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "build" / "fmus")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--stop-time", type=float, default=1.0)
    ap.add_argument("--only", default="")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--bin-dir", type=Path, default=BIN, help="folder of fmusim, fmuCheck.linux64")
    ap.add_argument("--host-env", type=Path, default=HOST_ENV, help="path of host-env.sh")
    args = ap.parse_args()
    BIN, HOST_ENV = args.bin_dir.resolve(), args.host_env.resolve()
    env = dict(os.environ)
    if args.host != "fmpy":
        env.update(c_host_env(str(ROOT / ".venv" / "bin" / "python")))
    models = ([m for m in args.only.split(",") if m]
              or sorted(p.stem for p in args.fmu_dir.glob("*.fmu")))
    result = {}
    with tempfile.TemporaryDirectory(prefix="h1_exits_") as tmp, \
            cf.ThreadPoolExecutor(args.jobs) as pool:
        for model in models:
            runs = list(pool.map(lambda i, model=model: one_run(args.host, model,
                                                                 args.fmu_dir.resolve(),
                                                                 args.stop_time, i, env,
                                                                 Path(tmp)),
                                 range(args.runs)))
            bad = [(rc, tail) for rc, _, tail in runs if rc != 0]
            devs = [d for _, d, _ in runs if d is not None]
            result[model] = {"runs": len(runs), "abnormal": len(bad),
                             "statuses": sorted({rc for rc, _ in bad}),
                             "examples": sorted({t for _, t in bad})[:3],
                             "outputs": len(devs), "max_rel_dev": max(devs) if devs else None}
            r = result[model]
            print(f"{args.host:8} {model:20} abnormal {r['abnormal']:2}/{r['runs']} "
                  f"statuses {r['statuses']} outputs {r['outputs']} max dev {r['max_rel_dev']} "
                  f"{r['examples']}", flush=True)
    total = sum(r["abnormal"] for r in result.values())
    print(f"{args.host:8} total abnormal {total}/{sum(r['runs'] for r in result.values())}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Write the FMI cross-check artefacts of the units from the built ``build/fmus/<Model>.fmu``.

The units are discovered (every ``components/<Model>/unit.toml``, :func:`unitdecl.discover_units`);
each declares its horizon and excitation amplitude in its ``[crosscheck]`` table.

Usage (from the repository root, after ``make fmus``)::

    python components/make_crosscheck.py                 # every unit
    python components/make_crosscheck.py --only L1Pitch  # some

For every unit it writes, beside the unit's sources, in the layout of the FMI cross-check rules
(``fmi-cross-check``: ``<Model>_in.csv``, ``<Model>_ref.csv``, ``<Model>_ref.opt``):

``components/<Model>/<Model>_in.csv``
    ``time`` and every input, one row per 0.01 s: a trim-consistent operating point (the nominal
    trim of the core vehicle) with a small deterministic excitation (sines of relative amplitude
    ``[crosscheck] amplitude``, default 1e-3; a step at 1 s), so that each unit's dynamics and
    adaptation are exercised. Not written for a unit without inputs (``ReferenceGenerator``).
``components/<Model>/<Model>_ref.csv``
    ``time`` and every output, as computed by ``fmpy.simulate_fmu`` (co-simulation, fixed step
    0.01 s, inputs from ``_in.csv``, start values otherwise), 17 significant digits.
``components/<Model>/<Model>_ref.opt``
    ``StartTime``, ``StopTime``, ``StepSize``, ``RelTol`` of that simulation.

Each FMU is simulated in a fresh subprocess (PythonFMU keeps a slave module's code for the life of
a process). The references change whenever a unit's design (e.g. controller gains in
``hsvl1/design.py``) changes: rerun this script and commit the files; ``tests/interop`` replays
them.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import fmpy
from fmpy.util import read_csv

from hsvl1.vehicle import Vehicle
from unitdecl import UnitDecl, UnitDeclError, unit_by_name

COMPONENTS = Path(__file__).resolve().parent
ROOT = COMPONENTS.parent
FMU_DIR = ROOT / "build" / "fmus"
START_TIME = 0.0
STEP_SIZE = 0.01
#: Relative tolerance the replay test applies (the unit is deterministic; see tests/interop).
REL_TOL = 1e-9


def units() -> dict[str, UnitDecl]:
    """Model name -> declaration of every unit under ``components/`` (discovered)."""
    return unit_by_name(COMPONENTS)


def paths(model: str) -> tuple[Path, Path, Path]:
    """``(_in.csv, _ref.csv, _ref.opt)`` of ``model``."""
    d = COMPONENTS / model
    return d / f"{model}_in.csv", d / f"{model}_ref.csv", d / f"{model}_ref.opt"


def stop_time(model: str) -> float:
    """Simulated horizon of ``model`` [s]: ``[crosscheck] stop_time`` of its ``unit.toml`` (the
    open-loop vehicle is statically unstable in pitch, so it is kept short; the reference generator
    runs past its steps at 70 s and 110 s)."""
    return units()[model].crosscheck_stop_time


def amplitude(model: str) -> float:
    """Relative excitation amplitude of ``model`` (``[crosscheck] amplitude`` of its unit.toml)."""
    return units()[model].crosscheck_amplitude


def _trim_point() -> dict[str, float]:
    """Nominal trim of the core vehicle: outputs and calculated trim inputs by name."""
    v = Vehicle()
    v.initialize([0.0, 0.0])
    point = dict(zip(Vehicle.output_names(), v.outputs(), strict=True))
    point.update(dict(zip((c.name for c in Vehicle.CALCULATED), v.calculated(), strict=True)))
    return point


def input_table(model: str, input_names: Sequence[str], trim: dict[str, float]
                ) -> list[list[float]]:
    """Rows ``[t, u_1, ...]`` of the excitation of ``model`` (see the module docstring)."""
    alias = {"Phi_c": "Phi_trim", "delta_e_c": "delta_e_trim", "V_ref": "V", "gamma_ref": "gamma"}
    zero = {"q_c", "Phi_a", "delta_e_a", "q_h"}
    base = [0.0 if n in zero else trim[alias.get(n, n)] for n in input_names]
    n_rows = int(round((stop_time(model) - START_TIME) / STEP_SIZE)) + 1
    rel_amp = amplitude(model)
    rows = []
    for k in range(n_rows):
        t = START_TIME + k * STEP_SIZE
        row = [t]
        for j, (name, b) in enumerate(zip(input_names, base, strict=True)):
            scale = max(abs(b), 1e-2 if name not in ("V", "V_ref", "h") else 1.0)
            amp = rel_amp * scale
            u = b + amp * math.sin(1.3 * t + 0.7 * j)
            if t >= 1.0 and name in ("V_ref", "gamma_ref", "q_c", "Phi_c"):
                u += 2 * amp
            row.append(u)
        rows.append(row)
    return rows


def _fmt(x: float) -> str:
    return repr(float(x))


def write_csv(path: Path, names: Sequence[str], rows: Sequence[Sequence[float]]) -> None:
    """CSV with a header (``time`` first) and shortest round-trip float formatting."""
    with path.open("w", newline="\n") as f:
        f.write(",".join(names) + "\n")
        for row in rows:
            f.write(",".join(_fmt(x) for x in row) + "\n")


def write_opt(path: Path, model: str) -> None:
    """The ``_ref.opt`` file of ``model``."""
    path.write_text(f"StartTime,{START_TIME!r}\nStopTime,{stop_time(model)!r}\n"
                    f"StepSize,{STEP_SIZE!r}\nRelTol,{REL_TOL!r}\n")


# -- the part that runs in the subprocess -------------------------------------------------------
def simulate(model: str, fmu: Path, in_csv: Path | None, out_json: Path) -> None:
    """Simulate ``fmu`` with fmpy as the cross-check rules describe; write outputs as JSON."""
    md = fmpy.read_model_description(str(fmu))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    kw = {}
    if in_csv is not None:
        kw["input"] = read_csv(str(in_csv))
    res = fmpy.simulate_fmu(str(fmu), start_time=START_TIME, stop_time=stop_time(model),
                            step_size=STEP_SIZE, output_interval=STEP_SIZE, output=outputs,
                            fmi_type="CoSimulation", **kw)
    out_json.write_text(json.dumps({"names": ["time"] + outputs,
                                    "rows": [[float(x) for x in r] for r in res.tolist()]}))


def run_simulation(model: str, fmu: Path, in_csv: Path | None, out_json: Path) -> None:
    """:func:`simulate` in a fresh interpreter; raise with its stderr on failure."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--simulate", model, str(fmu),
           str(in_csv) if in_csv else "-", str(out_json)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{model}: simulation failed (exit {proc.returncode}):\n"
                           f"{proc.stdout}\n{proc.stderr}")


def make(model: str, trim: dict[str, float]) -> None:
    """Write the three files of ``model``."""
    fmu = FMU_DIR / f"{model}.fmu"
    if not fmu.exists():
        raise FileNotFoundError(f"{fmu} is missing: run `make fmus` first")
    md = fmpy.read_model_description(str(fmu))
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    in_csv, ref_csv, ref_opt = paths(model)
    if inputs:
        write_csv(in_csv, ["time"] + inputs, input_table(model, inputs, trim))
    elif in_csv.exists():
        in_csv.unlink()
    tmp = ref_csv.with_suffix(".json.tmp")
    try:
        run_simulation(model, fmu, in_csv if inputs else None, tmp)
        data = json.loads(tmp.read_text())
    finally:
        tmp.unlink(missing_ok=True)
    write_csv(ref_csv, data["names"], data["rows"])
    write_opt(ref_opt, model)
    print(f"wrote {ref_csv.relative_to(ROOT)} ({len(data['rows'])} rows)")


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(description="Write the FMI cross-check files of the FMUs.")
    ap.add_argument("--only", default="", help="comma-separated model names")
    ap.add_argument("--simulate", nargs=4, metavar=("MODEL", "FMU", "IN_CSV", "OUT_JSON"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.simulate:
        model, fmu, in_csv, out_json = args.simulate
        simulate(model, Path(fmu), None if in_csv == "-" else Path(in_csv), Path(out_json))
        return 0
    try:
        declared = units()
    except UnitDeclError as exc:
        print(f"make_crosscheck: {exc}", file=sys.stderr)
        return 2
    models = [m for m in args.only.split(",") if m] or list(declared)
    unknown = sorted(set(models) - set(declared))
    if unknown:
        print(f"unknown model(s): {', '.join(unknown)}", file=sys.stderr)
        return 2
    trim = _trim_point()
    for model in models:
        make(model, trim)
    return 0


if __name__ == "__main__":
    sys.exit(main())

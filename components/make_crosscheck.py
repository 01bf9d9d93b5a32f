#!/usr/bin/env python3
"""Write the FMI cross-check artefacts of the six FMUs from the built ``build/fmus/<Model>.fmu``.

Usage (from the repository root, after ``make fmus``)::

    python components/make_crosscheck.py                 # all six units
    python components/make_crosscheck.py --only L1Pitch  # some

For every unit it writes, beside the unit's sources, in the layout of the FMI cross-check rules
(``fmi-cross-check``: ``<Model>_in.csv``, ``<Model>_ref.csv``, ``<Model>_ref.opt``):

``components/<Model>/<Model>_in.csv``
    ``time`` and every input, one row per 0.01 s: a trim-consistent operating point (the nominal
    trim of the core vehicle) with a small deterministic excitation (sines of relative amplitude
    1e-3, a step at 1 s), so that each unit's dynamics and adaptation are exercised. Not written
    for ``ReferenceGenerator``, which has no inputs.
``components/<Model>/<Model>_ref.csv``
    ``time`` and every output, as computed by ``fmpy.simulate_fmu`` (co-simulation, fixed step
    0.01 s, inputs from ``_in.csv``, start values otherwise), 17 significant digits.
``components/<Model>/<Model>_ref.opt``
    ``StartTime``, ``StopTime``, ``StepSize``, ``RelTol`` of that simulation.

Each FMU is simulated in a fresh subprocess (PythonFMU keeps a slave module's code for the life of a
process). The references change whenever a unit's design (e.g. controller gains in
``hsvl1/design.py``) changes: rerun this script and commit the files; ``tests/interop`` replays them.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Sequence

COMPONENTS = Path(__file__).resolve().parent
ROOT = COMPONENTS.parent
FMU_DIR = ROOT / "build" / "fmus"
MODELS = ("HypersonicVehicle", "BaselineController", "L1Velocity", "L1FlightPath", "L1Pitch",
          "ReferenceGenerator")

START_TIME = 0.0
STEP_SIZE = 0.01
#: Horizon per unit [s]; the open-loop vehicle is statically unstable in pitch, so it is kept short;
#: the reference generator runs past its steps at 70 s and 110 s.
STOP_TIME = {"HypersonicVehicle": 2.0, "ReferenceGenerator": 120.0}
DEFAULT_STOP_TIME = 5.0
#: Relative tolerance the replay test applies (the unit is deterministic; see tests/interop).
REL_TOL = 1e-9


def paths(model: str) -> tuple[Path, Path, Path]:
    """``(_in.csv, _ref.csv, _ref.opt)`` of ``model``."""
    d = COMPONENTS / model
    return d / f"{model}_in.csv", d / f"{model}_ref.csv", d / f"{model}_ref.opt"


def stop_time(model: str) -> float:
    """Simulated horizon of ``model`` [s]."""
    return STOP_TIME.get(model, DEFAULT_STOP_TIME)


def _trim_point() -> dict[str, float]:
    """Nominal trim of the core vehicle: outputs and calculated trim inputs by name."""
    sys.path.insert(0, str(COMPONENTS))
    from hsvl1.vehicle import Vehicle

    v = Vehicle()
    v.initialize([0.0, 0.0])
    point = dict(zip(Vehicle.output_names(), v.outputs()))
    point.update(dict(zip((c.name for c in Vehicle.CALCULATED), v.calculated())))
    return point


def input_table(model: str, input_names: Sequence[str], trim: dict[str, float]
                ) -> list[list[float]]:
    """Rows ``[t, u_1, ...]`` of the excitation of ``model`` (see the module docstring)."""
    alias = {"Phi_c": "Phi_trim", "delta_e_c": "delta_e_trim", "V_ref": "V", "gamma_ref": "gamma"}
    zero = {"q_c", "Phi_a", "delta_e_a"}
    base = [0.0 if n in zero else trim[alias.get(n, n)] for n in input_names]
    n_rows = int(round((stop_time(model) - START_TIME) / STEP_SIZE)) + 1
    rows = []
    for k in range(n_rows):
        t = START_TIME + k * STEP_SIZE
        row = [t]
        for j, (name, b) in enumerate(zip(input_names, base)):
            scale = max(abs(b), 1e-2 if name not in ("V", "V_ref", "h") else 1.0)
            amp = (1e-4 if model == "HypersonicVehicle" else 1e-3) * scale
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
    import fmpy
    from fmpy.util import read_csv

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
    import fmpy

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
    models = [m for m in args.only.split(",") if m] or list(MODELS)
    unknown = sorted(set(models) - set(MODELS))
    if unknown:
        print(f"unknown model(s): {', '.join(unknown)}", file=sys.stderr)
        return 2
    trim = _trim_point()
    for model in models:
        make(model, trim)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Run the built units and the SSP with fmpy in whatever Python runs this script (a host
environment of :mod:`host_envs`, or the project's venv for the comparison), and write what they
produced as JSON.

``python host_fmpy_driver.py OUT.json FMU_DIR SSP T_END`` writes ``{"python": ..., "scipy":
{"importable": ..., "imported": ...}, "units": {model: {"default": rows, "replay": rows}},
"ssp": {name: column}}``: for every FMU in ``FMU_DIR``, a run of ``T_END`` s at 0.01 s with every
default (inputs at their start values) and, when the unit has a cross-check input file
(``components/<Model>/<Model>_in.csv``), the replay of it over the horizon of its ``_ref.opt``;
then ``fmpy.ssp.simulate_ssp`` of ``SSP`` over ``T_END`` s. Rows are lists of floats (JSON keeps
them exact).
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
from fmpy import read_csv, simulate_fmu
from fmpy.ssp.simulation import simulate_ssp

ROOT = Path(__file__).resolve().parents[2]


def _rows(result: np.ndarray) -> list[list[float]]:
    return [[float(x) for x in row] for row in result.tolist()]


def _opt_stop(model: str) -> float:
    for line in (ROOT / "components" / model / f"{model}_ref.opt").read_text().splitlines():
        key, _, value = line.partition(",")
        if key.strip() == "StopTime":
            return float(value)
    raise ValueError(f"{model}_ref.opt has no StopTime")


def main(out: str, fmu_dir: str, ssp: str, t_end: float) -> None:
    units = {}
    for fmu in sorted(Path(fmu_dir).glob("*.fmu")):
        model = fmu.stem
        entry = {"default": _rows(simulate_fmu(str(fmu), stop_time=t_end, output_interval=0.01))}
        inputs = ROOT / "components" / model / f"{model}_in.csv"
        if inputs.exists():
            result = simulate_fmu(str(fmu), stop_time=_opt_stop(model), output_interval=0.01,
                                  input=read_csv(str(inputs)))
            entry["replay"] = _rows(result)
        units[model] = entry
    system = simulate_ssp(ssp, stop_time=t_end, step_size=0.01)
    scipy = {"importable": importlib.util.find_spec("scipy") is not None,
             "imported": "scipy" in sys.modules}  # before the miss, which imports it if it can
    messages: list = []

    def log(env, name, status, category, message):
        messages.append([status, message.decode("utf-8", "replace")])

    try:
        simulate_fmu(str(Path(fmu_dir) / "HypersonicVehicle.fmu"), stop_time=0.02,
                     output_interval=0.01, start_values={"V_init": 7000.0}, debug_logging=True,
                     logger=log)
        outcome = "ran"
    except Exception as exc:  # fmpy's FMICallException: the status the unit returned
        outcome = type(exc).__name__
    doc = {"python": list(sys.version_info[:3]),
           "scipy": scipy,
           "units": units,
           "ssp": {name: [float(x) for x in system[name]] for name in system.dtype.names},
           "miss": {"outcome": outcome, "messages": messages}}
    Path(out).write_text(json.dumps(doc))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]))

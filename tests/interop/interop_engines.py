"""Run the packed system in one engine and save comparable arrays (a script, one engine per
process).

Usage::

    python tests/interop/interop_engines.py ENGINE --ssp build/HypersonicL1.ssp --t-end 20 \\
        --out result.npz [--set Component.variable=value ...]

``ENGINE`` is ``master`` (the project's master, :func:`cosim.engine.dispatch.run_one`, Jacobi
scheme), ``libcosim`` (``libcosimpy``'s ``CosimExecution.from_ssp_file`` on the unpacked archive) or
``fmpy-ssp`` (``fmpy.ssp.simulate_ssp`` on the archive itself). With ``--scenario S --controller
C`` the master plans that run from ``scenarios.toml`` (:func:`cosim.study.api.plan`) and libcosim
loads the archive's SSD variant ``C_S.ssd`` with its SSV parameter sets
(:mod:`cosim.study.parameter_sets`) instead of ``SystemStructure.ssd``. Every engine runs in a fresh
process: PythonFMU runs the slave code inside the host interpreter and caches modules by name, and
``fmpy.ssp`` deletes its unzip directories when it is done.

The saved ``.npz`` holds ``time`` (``t_k = k h`` for ``k = 1 .. n``) and one array per name of
:data:`SIGNALS`, aligned on one convention: the value *after* the step that ends at ``t_k``, i.e.

* vehicle outputs (continuous unit): the state at ``t_k``;
* controller outputs (sampled units): what the unit holds over ``[t_{k-1}, t_k)``.

The project's master logs row ``k`` with the vehicle at ``t_k`` and the commands held over
``[t_k, t_{k+1})`` (see ``cosim/engine/schedule.py``); libcosim's observer reports the values after
each step; ``fmpy.ssp`` labels the values after the step from ``t`` with the step's *start* time
``t``. The conversions below undo those labels so the arrays can be compared element by element.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

H = 0.01

#: (component, variable) compared between engines.
SIGNALS: tuple[tuple[str, str], ...] = (
    ("HypersonicVehicle", "V"), ("HypersonicVehicle", "gamma"), ("HypersonicVehicle", "theta"),
    ("HypersonicVehicle", "q"), ("HypersonicVehicle", "h"), ("HypersonicVehicle", "alpha"),
    ("HypersonicVehicle", "Phi"), ("HypersonicVehicle", "delta_e"),
    ("ReferenceGenerator", "V_ref"), ("ReferenceGenerator", "gamma_ref"),
    ("BaselineController", "Phi_c"), ("BaselineController", "delta_e_c"),
    ("L1Velocity", "Phi_a"), ("L1FlightPath", "q_c"), ("L1Pitch", "delta_e_a"),
    ("L1Pitch", "q_h"),                       # connected to L1FlightPath (saturation-aware law)
)
CONTINUOUS = {"HypersonicVehicle"}


def key(component: str, variable: str) -> str:
    """Array name in the ``.npz`` file."""
    return f"{component}.{variable}"


def _parse_sets(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, value = item.split("=", 1)
        out[name] = float(value)
    return out


def run_master(ssp: str, t_end: float, sets: dict[str, float],
               case: tuple[str, str] | None = None) -> dict[str, np.ndarray]:
    """The project's master (FMI engine) in Jacobi mode (``case``: scenario and controller
    configuration planned from ``scenarios.toml``)."""
    from cosim.common.types import RunSpec
    from cosim.engine.dispatch import run_one
    from cosim.study import api
    from cosim.study.scenarios import load_scenarios

    if case is not None:
        specs, _ = api.plan([case[0]], [case[1]], t_end=t_end, ssp=ssp, scheme="jacobi",
                            overrides=sets)
        spec = specs[0]
    else:
        spec = RunSpec(ssp=ssp, scenario="I", controller="augmented", t_end=t_end,
                       scheme="jacobi", start_values=sets, envelope=load_scenarios().envelope,
                       label="interop")
    res = run_one(spec)
    if res.status != "ok":
        raise RuntimeError(f"master run {res.status}: {res.message}")
    n = spec.n_steps()
    out = {"time": np.arange(1, n + 1) * H}
    for comp, var in SIGNALS:
        if comp in spec.drop:
            continue
        col = res.signal(var) if var in res.names else res.signal(f"{comp}.{var}")
        # continuous: row k is the state at t_k -> rows 1..n; sampled: row k holds [t_k, t_k+1)
        out[key(comp, var)] = col[1:n + 1] if comp in CONTINUOUS else col[0:n]
    return out


def run_libcosim(ssp: str, t_end: float, sets: dict[str, float],
                 case: tuple[str, str] | None = None) -> dict[str, np.ndarray]:
    """libcosim on the unpacked archive, ``real_initial_value`` for the start values (``case``:
    the SSD variant of that scenario and configuration)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    tmp = tempfile.mkdtemp(prefix="interop_libcosim_")
    with zipfile.ZipFile(ssp) as z:
        z.extractall(tmp)
    path = tmp if case is None else str(Path(tmp) / f"{case[1]}_{case[0]}.ssd")
    ex = CosimExecution.from_ssp_file(ssp_path=path, step_size=int(round(H * 1e9)))
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            for c, i in index.items()}
    for name, value in sets.items():
        comp, var = name.split(".", 1)
        ex.real_initial_value(slave_index=index[comp], variable_reference=refs[comp][var],
                              value=value)
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    comps = sorted({c for c, _ in SIGNALS if c in index})
    n = int(round(t_end / H))
    rows: dict[str, list[list[float]]] = {c: [] for c in comps}
    for _ in range(n):
        if not ex.step():
            raise RuntimeError("libcosim step failed")
        for c in comps:
            vrs = [refs[c][v] for cc, v in SIGNALS if cc == c]
            rows[c].append(obs.last_real_values(slave_index=index[c], variable_references=vrs))
    out = {"time": np.arange(1, n + 1) * H}
    for c in comps:
        arr = np.array(rows[c])
        for j, v in enumerate(v for cc, v in SIGNALS if cc == c):
            out[key(c, v)] = arr[:, j]
    return out


def run_fmpy_ssp(ssp: str, t_end: float, sets: dict[str, float],
                 case: tuple[str, str] | None = None) -> dict[str, np.ndarray]:
    """``fmpy.ssp.simulate_ssp`` with its own ``parameter_set`` argument for the start values."""
    if case is not None:
        raise SystemExit("fmpy-ssp: --scenario is not supported (fmpy.ssp ignores the SSD's "
                         "parameter bindings)")
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    pset = ParameterSet(name="interop")
    for name, value in sets.items():
        pset.parameters.append(Parameter(name=name, type="Real", value=repr(value)))
    res = simulate_ssp(ssp, start_time=0.0, stop_time=t_end, step_size=H,
                       parameter_set=pset if sets else None)
    n = int(round(t_end / H))
    if len(res) < n:
        raise RuntimeError(f"fmpy.ssp returned {len(res)} rows, expected {n}")
    res = res[:n]  # time accumulates by addition; drop a possible extra last step
    # row j: values after the step starting at its label t_j -> end of step t_{j+1}
    out = {"time": np.arange(1, n + 1) * H}
    for comp, var in SIGNALS:
        out[key(comp, var)] = np.asarray(res[key(comp, var)], dtype=float)
    return out


ENGINES = {"master": run_master, "libcosim": run_libcosim, "fmpy-ssp": run_fmpy_ssp}


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("engine", choices=sorted(ENGINES))
    ap.add_argument("--ssp", required=True)
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--out", required=True)
    ap.add_argument("--set", action="append", default=[], metavar="C.V=X")
    ap.add_argument("--scenario", default=None)
    ap.add_argument("--controller", default="augmented")
    args = ap.parse_args(argv)
    case = None if args.scenario is None else (args.scenario, args.controller)
    data = ENGINES[args.engine](args.ssp, args.t_end, _parse_sets(args.set), case)
    np.savez(args.out, **data)
    return 0


if __name__ == "__main__":
    sys.exit(main())

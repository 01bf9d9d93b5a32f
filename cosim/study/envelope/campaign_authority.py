"""Authority test of every lost run of a Monte-Carlo campaign.

A campaign's ``runs.csv`` (:mod:`cosim.study.montecarlo`) keeps metrics only; the lost runs
(status ``unstable``) are run again with their time series (same scenario, controller, seed,
horizon and system; the direct engine is bit-identical to the FMI engine), checked to leave the
envelope at the recorded time, and classified by :func:`cosim.study.authority.classify`, in the
worker (:data:`cosim.study.reducers.CLASSIFIED`: the time series do not travel back, so memory
stays flat in the number of losses).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from collections.abc import Callable, Sequence
from pathlib import Path

from cosim.common.files import csv_text
from cosim.common.types import ConfigError, RunResult
from cosim.runner.execution import execute
from cosim.study import api
from cosim.study.authority import AUTHORITY_LIMITED, Authority, recovery_text
from cosim.study.reducers import CLASSIFIED
from cosim.system.archives import InputError, read_bounded

AUTHORITY_COLUMNS = ("seed", "scenario", "controller", "t_unstable", "verdict", "t_no_return",
                     "no_trim_s", "elevator_margin_min_deg", "engine_margin_min", "recovery",
                     "engine")


def lost_rows(runs_csv: str | Path) -> list[dict[str, str]]:
    """The ``unstable`` rows of a campaign's ``runs.csv``.

    Raises
    ------
    ConfigError
        The file is missing or lacks the columns seed, scenario, controller, status, t_unstable.
    """
    path = Path(runs_csv)
    if not path.exists():
        raise ConfigError(f"--campaign {path}: no such file")
    try:  # a regular file within the member limit (cosim/README.md, "Input limits")
        text = read_bounded(path, label=f"--campaign {path}").decode("utf-8")
    except InputError as exc:
        raise ConfigError(str(exc)) from None
    except UnicodeDecodeError:
        raise ConfigError(f"--campaign {path}: not a runs.csv (not UTF-8 text)") from None
    reader = csv.DictReader(io.StringIO(text, newline=""))
    need = {"seed", "scenario", "controller", "status", "t_unstable"}
    missing = need - set(reader.fieldnames or ())
    if missing:
        raise ConfigError(f"--campaign {path}: not a runs.csv (missing column(s) "
                          f"{', '.join(sorted(missing))})")
    return [r for r in reader if r["status"] == "unstable"]


def rerun_and_classify(rows: Sequence[dict[str, str]], *, t_end: float, ssp: str | Path,
                       engine: str = "direct", workers: int | None = None,
                       scheduler: str | None = None,
                       on_result: Callable[[RunResult], object] | None = None
                       ) -> list[dict[str, object]]:
    """Re-run each lost row with data and classify it; one output row per input row.

    Raises
    ------
    ConfigError
        A re-run does not leave the envelope at the recorded time (the campaign is not
        reproducible with this system), or failed.
    """
    specs = []
    for r in rows:
        (spec,), _ = api.plan([r["scenario"]], [r["controller"]], t_end=t_end,
                              seed=int(r["seed"]), ssp=ssp, engine=engine)
        specs.append(dataclasses.replace(spec, reduce=CLASSIFIED))
    results = execute(specs, workers=workers, scheduler=scheduler, progress=False,
                      on_result=on_result)
    out: list[dict[str, object]] = []
    for r, res in zip(rows, results, strict=True):
        want = float(r["t_unstable"])
        if res.status != "unstable" or not math.isclose(res.t_unstable or -1.0, want,
                                                         abs_tol=1e-6):
            raise ConfigError(f"re-run of seed {r['seed']} {r['scenario']} {r['controller']} "
                              f"gave {res.status} at {res.t_unstable}, campaign says unstable at "
                              f"{want}: {res.message}")
        if "classified" not in res.info:
            raise ConfigError(f"re-run of seed {r['seed']} {r['scenario']} {r['controller']}: "
                              f"authority test not made: {res.info.get('classify_error')}")
        a = Authority(**res.info["classified"])
        out.append({"seed": r["seed"], "scenario": r["scenario"], "controller": r["controller"],
                    "t_unstable": f"{a.t_loss:.2f}", "verdict": a.verdict,
                    "t_no_return": f"{a.t_no_return:.2f}", "no_trim_s": f"{a.no_trim_s:.2f}",
                    "elevator_margin_min_deg": f"{math.degrees(a.elevator_margin_min):.3f}",
                    "engine_margin_min": f"{a.engine_margin_min:.4f}",
                    "recovery": recovery_text(a), "engine": engine})
    return out


def authority_csv(rows: Sequence[dict[str, object]]) -> str:
    """``authority.csv`` text."""
    return csv_text(rows, AUTHORITY_COLUMNS)


def summary(rows: Sequence[dict[str, object]]) -> list[str]:
    """``"scenario VI augmented: 16 lost, of which N authority-limited"`` lines."""
    groups: dict[tuple[str, str], list[dict[str, object]]] = {}
    for r in rows:
        groups.setdefault((str(r["scenario"]), str(r["controller"])), []).append(r)
    lines = []
    for (s, c), rs in groups.items():
        n_auth = sum(r["verdict"] == AUTHORITY_LIMITED for r in rs)
        el = [float(str(r["elevator_margin_min_deg"])) for r in rs]
        lead = [float(str(r["t_unstable"])) - float(str(r["t_no_return"])) for r in rs]
        held = [str(r["seed"]) for r in rs if r.get("recovery") == "holds"]
        lines.append(f"- scenario {s} {c}: {len(rs)} lost, of which {n_auth} authority-limited "
                     f"and {len(rs) - n_auth} controller-lost; point of no return "
                     f"{min(lead):.2f} .. {max(lead):.2f} s before the loss; smallest elevator "
                     f"static margin in the 10 s before it {min(el):.2f} .. {max(el):.2f} deg; "
                     f"the recovery law, from 1 s before the point of no return, holds the "
                     f"vehicle in {len(held)} of {len(rs)}"
                     + (f" (seeds {', '.join(held)})" if held else "") + ".")
    return lines

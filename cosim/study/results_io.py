"""Output files of docs/spec.md, section 6, each written atomically (temp file in the same
directory, then
``os.replace``), so that an interrupted run never leaves a half-written file.

- ``OUT/timeseries/<name>.csv``: quoted header, a second quoted row with the unit of each column
  (:mod:`cosim.study.signal_units`: angles in ``rad``, as the units compute them), first column
  ``time``, then :data:`TIMESERIES_COLUMNS` and the augmentation signals present, one row per
  logged step (``pandas.read_csv(path, header=[0, 1])`` reads both header rows).
- ``OUT/timeseries/<name>.mat`` / ``.parquet`` (``--format``): the same columns, lossless, with
  the units and the run's record inside (:mod:`cosim.study.timeseries_formats`).
- ``OUT/metrics.csv`` and ``OUT/metrics.md`` (see :mod:`cosim.study.metrics`); a run that ended in
  ``error`` has its four rows with value ``nan`` and status ``error``.
- ``OUT/run_metadata.json``: tool versions, FMU GUIDs, seeds, scheme, engine, wall time per run.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.common.files import atomic_write, jsonable, tool_versions
from cosim.common.types import RunResult
from cosim.study import timeseries_formats
from cosim.study.metrics import (
    METRICS,
    VARIABLES,
    MetricRow,
    metrics_csv,
    metrics_markdown,
    run_metrics,
)
from cosim.study.signal_units import result_units
from hsvl1.parameters import load_paper_results

#: Columns every time series has (docs/spec.md, section 6), after ``time``.
TIMESERIES_COLUMNS: tuple[str, ...] = (
    "V", "V_ref", "gamma", "gamma_ref", "theta", "q", "h", "alpha", "Phi", "delta_e", "Phi_c",
    "delta_e_c")
#: Further columns written when the run has them.
EXTRA_COLUMNS: tuple[str, ...] = (
    "Phi_b", "delta_e_b", "Phi_a", "delta_e_a", "theta_c", "q_c", "eta1", "eta2",
    "d_Phi", "d_delta_e")


def timeseries_columns(result: RunResult, full: bool = False) -> list[str]:
    """Columns of the time series of ``result`` (all logged signals when ``full``)."""
    if full:
        return list(result.names)
    cols = [c for c in TIMESERIES_COLUMNS if result.has(c)]
    cols += [c for c in EXTRA_COLUMNS if result.has(c) and c not in cols]
    return cols


def format_rows(table: np.ndarray, formats: Sequence[str], delimiter: str = ",") -> str:
    """The rows of a 2-D float table as text, one line per row (``\n`` line ends).

    Byte for byte what ``numpy.savetxt(buf, table, fmt=formats, delimiter=delimiter)`` writes,
    made in one ``%`` operation on one format string for the whole table (``printf``-style
    formatting of every value, as ``savetxt`` does row by row; ``tests/cosim/test_results_io.py``
    checks the identity on negative zero, tiny, huge, non-finite and integral values).

    Parameters
    ----------
    table : numpy.ndarray
        Shape ``(rows, len(formats))``.
    formats : sequence of str
        One ``%``-format per column, e.g. ``"%.12g"``.
    delimiter : str
        Between the values of a row.

    Raises
    ------
    ValueError
        If ``table`` is not 2-D with one column per format.
    """
    table = np.asarray(table, dtype=float)
    if table.ndim != 2 or table.shape[1] != len(formats):
        raise ValueError(f"format_rows: a table of {len(formats)} column(s) expected, got shape "
                         f"{table.shape}")
    if table.shape[0] == 0:
        return ""
    line = delimiter.join(formats) + "\n"
    return (line * table.shape[0]) % tuple(table.ravel().tolist())


def timeseries_csv(result: RunResult, full: bool = False) -> str:
    """Time-series CSV text of a run (quoted header, then the quoted units row; values with 12
    significant digits, the time with 10), written by :func:`format_rows` straight from the run's
    logged array."""
    cols = timeseries_columns(result, full)
    units = result_units(result)
    idx = [result.names.index(c) for c in cols]
    if result.data.size:
        table = np.empty((result.data.shape[0], len(cols) + 1))
        table[:, 0] = result.time
        table[:, 1:] = result.data[:, idx]
        table += 0.0  # no "-0" in the file
    else:
        table = np.zeros((0, len(cols) + 1))
    header = ",".join(f'"{c}"' for c in ["time"] + cols) + "\n"
    unit_row = ",".join(f'"{units.get(c, "")}"' for c in ["time"] + cols) + "\n"
    formats = ["%.10g"] + ["%.12g"] * len(cols)
    return header + unit_row + format_rows(table, formats)


def timeseries_table(result: RunResult, full: bool = False) -> dict[str, np.ndarray]:
    """``{"time": ..., column: ...}`` of the time series of ``result`` (the CSV's columns)."""
    cols = timeseries_columns(result, full)
    table = {"time": np.asarray(result.time, dtype=np.float64)}
    for c in cols:
        table[c] = np.asarray(result.signal(c), dtype=np.float64)
    return table


def has_timeseries(result: RunResult) -> bool:
    """True if ``result`` gets a time-series file (it logged at least one row; a run that failed
    part-way keeps its data up to the failure)."""
    return result.data.ndim == 2 and result.data.shape[0] > 0 and result.data.size > 0


def timeseries_files(name: str, formats: Sequence[str] = ("csv",)) -> list[str]:
    """The file names of run ``name``'s time series in ``formats`` (``timeseries/`` entries)."""
    return [f"{name}.{fmt}" for fmt in formats]


def write_timeseries(out: str | os.PathLike[str], result: RunResult, full: bool = False,
                     formats: Sequence[str] = ("csv",)) -> Path:
    """Write ``OUT/timeseries/<name>.<fmt>`` for each of ``formats`` (:data:`TIMESERIES_FORMATS`);
    returns the first file."""
    where = Path(out) / "timeseries"
    written: list[Path] = []
    for fmt in formats:
        path = where / f"{result.spec.name}.{fmt}"
        if fmt == "csv":
            written.append(atomic_write(path, timeseries_csv(result, full)))
            continue
        table, units, meta = timeseries_table(result, full), result_units(result), \
            run_record(result)
        writer = timeseries_formats.write_mat if fmt == "mat" else timeseries_formats.write_parquet
        written.append(writer(path, table, units, meta))
    return written[0]


#: The formats ``--format`` accepts (:mod:`cosim.study.timeseries_formats`).
TIMESERIES_FORMATS = timeseries_formats.FORMATS


def _split_row(line: str) -> list[str]:
    return [h.strip().strip('"') for h in line.strip().split(",")]


def read_timeseries_units(path: str | os.PathLike[str]) -> dict[str, str]:
    """The unit of each column of a time-series CSV (its second header row; ``{}`` for a file of
    the format before the units row)."""
    with open(path, encoding="utf-8") as f:
        header = _split_row(f.readline())
        second = f.readline()
    if not second.lstrip().startswith('"'):
        return {}
    return dict(zip(header, _split_row(second), strict=True))


def read_timeseries(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read a time-series CSV back into ``{column: array}`` (the units row, when present, is
    skipped: :func:`read_timeseries_units` reads it)."""
    with open(path, encoding="utf-8") as f:
        header = _split_row(f.readline())
        pos = f.tell()
        if not f.readline().lstrip().startswith('"'):  # a file without the units row
            f.seek(pos)
        data = np.loadtxt(f, delimiter=",", ndmin=2)
    return {h: data[:, i] for i, h in enumerate(header)}


def run_record(result: RunResult, formats: Sequence[str] = ("csv",)) -> dict[str, Any]:
    """The metadata of one run as plain JSON values (``timeseries``: its first time-series file,
    ``timeseries_files`` all of them, one per format; ``units`` of the time series' columns)."""
    s = result.spec
    info = dict(result.info)
    files = ([f"timeseries/{f}" for f in timeseries_files(s.name, formats)]
             if has_timeseries(result) else [])
    return {
        "name": s.name, "scenario": s.scenario, "controller": s.controller,
        "status": result.status, "t_unstable": result.t_unstable, "message": result.message,
        "engine": s.engine, "scheme": s.scheme, "seed": s.seed, "t_end": s.t_end,
        "step": s.step, "dropped_components": list(s.drop),
        "wall_time_s": info.pop("wall_time_s", None), "steps": info.pop("steps", None),
        "fmu_guids": info.pop("guids", {}), "calculated": result.calculated,
        "timeseries": files[0] if files else None, "timeseries_files": files,
        "units": result_units(result),
        "fmu_messages": result.fmu_messages[:50], **jsonable(info),
    }


def write_metadata(out: str | os.PathLike[str], results: Iterable[RunResult],
                   extra: Mapping[str, Any] | None = None) -> Path:
    """Write ``OUT/run_metadata.json`` (tool versions, options, one record per run)."""
    extra = dict(extra or {})
    formats = tuple((extra.get("options") or {}).get("formats") or ("csv",))
    doc = {"tools": tool_versions(), **jsonable(extra),
           "runs": [run_record(r, formats) for r in results]}
    return atomic_write(Path(out) / "run_metadata.json", json.dumps(doc, indent=2) + "\n")


def error_rows(result: RunResult) -> list[MetricRow]:
    """The four ``metrics.csv`` rows of a run that ended in ``error``: value NaN, status
    ``error``, no ``t_unstable`` (the reason is in ``metrics.md``, ``run_metadata.json`` and the
    README); none for any other status."""
    if result.status != "error":
        return []
    s = result.spec
    return [MetricRow(s.scenario, s.controller, var, metric, math.nan, "error", None)
            for var, _ref, _scale, _unit in VARIABLES for metric in METRICS]


def write_metrics(out: str | os.PathLike[str], results: Sequence[RunResult],
                  paper: Mapping[str, Any] | None = None) -> tuple[Path, Path]:
    """Write ``OUT/metrics.csv`` and ``OUT/metrics.md`` for the given runs."""
    rows = [row for r in results for row in run_metrics(r)]
    failed = [row for r in results for row in error_rows(r)]
    failures = {r.spec.name: r.message for r in results if r.status == "error"}
    if paper is None:
        try:
            paper = load_paper_results()
        except Exception:  # the tables are a comparison aid, not required
            paper = {}
    return (atomic_write(Path(out) / "metrics.csv", metrics_csv(rows + failed)),
            atomic_write(Path(out) / "metrics.md", metrics_markdown(rows, paper, failures)))

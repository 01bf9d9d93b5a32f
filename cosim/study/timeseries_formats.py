"""Binary formats of a run's time series: MATLAB (``.mat``) and Apache Parquet (``.parquet``).

Both are lossless (IEEE doubles as the engine logged them, unlike the CSV's 12 significant
digits) and carry the units and the run's metadata inside the file:

* ``.mat`` (:func:`scipy.io.savemat`, MATLAB 5 format, readable by MATLAB, Octave and
  :func:`scipy.io.loadmat`): one column vector per signal under a valid MATLAB name (``time``,
  ``V``, ``gamma``, ...; a ``Component.name`` column becomes ``Component_name``), ``names`` the
  original column names in file order, ``units`` a struct of unit strings by variable name, and
  ``metadata`` the run's record of ``run_metadata.json`` as JSON text (``jsondecode(metadata)``
  in MATLAB).
* ``.parquet`` (:mod:`pyarrow.parquet`): one float64 column per signal under its own name, each
  field's metadata ``unit``; the schema's metadata ``hsvl1.units`` and ``hsvl1.metadata`` (JSON).
  ``pandas.read_parquet`` reads it; :func:`read_parquet` gives the arrays, units and metadata.

The selection of formats is ``--format csv,mat,parquet`` (:data:`FORMATS`).
"""

from __future__ import annotations

import io
import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.common.files import atomic_write, jsonable

#: The time-series formats a batch can write, by file extension.
FORMATS: tuple[str, ...] = ("csv", "mat", "parquet")
_MATLAB_NAME = re.compile(r"[^A-Za-z0-9_]")


def parse_formats(text: str | Sequence[str]) -> tuple[str, ...]:
    """The formats of ``--format`` (comma-separated, or a sequence), unique, in the given order.

    Raises
    ------
    ValueError
        For an empty selection or a format not in :data:`FORMATS` (the message names it).
    """
    items = [x.strip().lower() for x in (text.split(",") if isinstance(text, str) else text)]
    items = [x for x in items if x]
    if not items:
        raise ValueError(f"--format is empty (choose from {', '.join(FORMATS)})")
    for x in items:
        if x not in FORMATS:
            raise ValueError(f"--format {x!r} is not one of {', '.join(FORMATS)}")
    return tuple(dict.fromkeys(items))


def matlab_name(column: str) -> str:
    """A valid MATLAB variable name for ``column`` (``HypersonicVehicle.Phi`` ->
    ``HypersonicVehicle_Phi``; a leading digit or underscore gets the prefix ``x``)."""
    name = _MATLAB_NAME.sub("_", column)
    return name if name[:1].isalpha() else f"x{name}"


def _metadata_text(metadata: Mapping[str, Any]) -> str:
    return json.dumps(jsonable(dict(metadata)), sort_keys=True)


def mat_bytes(table: Mapping[str, np.ndarray], units: Mapping[str, str],
              metadata: Mapping[str, Any]) -> bytes:
    """The ``.mat`` file of ``table`` (``{column: 1-D array}``, ``time`` first; module docstring).

    Raises
    ------
    ValueError
        If two columns map to the same MATLAB name.
    """
    names = list(table)
    mnames = [matlab_name(n) for n in names]
    if len(set(mnames)) != len(mnames):
        raise ValueError(f"columns {names} do not map to distinct MATLAB names")
    from scipy.io import savemat  # lazy: only a batch writing .mat pays for scipy.io

    doc: dict[str, Any] = {m: np.asarray(table[n], dtype=np.float64).reshape(-1, 1)
                           for n, m in zip(names, mnames, strict=True)}
    doc["names"] = np.array(names, dtype=object)
    doc["units"] = {m: units.get(n, "") for n, m in zip(names, mnames, strict=True)}
    doc["metadata"] = _metadata_text(metadata)
    buf = io.BytesIO()
    savemat(buf, doc, do_compression=True, oned_as="column")
    return buf.getvalue()


def write_mat(path: Path, table: Mapping[str, np.ndarray], units: Mapping[str, str],
              metadata: Mapping[str, Any]) -> Path:
    """Write :func:`mat_bytes` atomically to ``path``."""
    return atomic_write(path, mat_bytes(table, units, metadata))


def read_mat(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, str], dict[str, Any]]:
    """``(columns, units, metadata)`` of a ``.mat`` file of :func:`write_mat`, columns under
    their original names."""
    from scipy.io import loadmat

    doc = loadmat(str(path), squeeze_me=True, chars_as_strings=True)
    names = [str(n) for n in np.atleast_1d(doc["names"])]
    units_struct = doc["units"]
    columns = {n: np.atleast_1d(np.asarray(doc[matlab_name(n)], dtype=np.float64))
               for n in names}
    units = {n: _mat_text(units_struct[matlab_name(n)]) for n in names}
    return columns, units, json.loads(str(doc["metadata"]))


def _mat_text(value: Any) -> str:
    """A string read back by :func:`scipy.io.loadmat` (``""`` for MATLAB's empty char array)."""
    a = np.asarray(value)
    while a.dtype == object and a.size == 1:
        a = np.asarray(a.item())
    return "" if a.size == 0 else str(a.item()) if a.ndim == 0 else "".join(map(str, a.ravel()))


def parquet_bytes(table: Mapping[str, np.ndarray], units: Mapping[str, str],
                  metadata: Mapping[str, Any]) -> bytes:
    """The ``.parquet`` file of ``table`` (module docstring)."""
    import pyarrow as pa  # lazy: only a batch writing Parquet pays for pyarrow
    import pyarrow.parquet as pq

    fields = [pa.field(n, pa.float64(), metadata={"unit": units.get(n, "")}) for n in table]
    schema = pa.schema(fields, metadata={
        "hsvl1.units": json.dumps({n: units.get(n, "") for n in table}),
        "hsvl1.metadata": _metadata_text(metadata)})
    arrow = pa.table({n: np.asarray(v, dtype=np.float64) for n, v in table.items()},
                     schema=schema)
    buf = io.BytesIO()
    pq.write_table(arrow, buf, compression="zstd")
    return buf.getvalue()


def write_parquet(path: Path, table: Mapping[str, np.ndarray], units: Mapping[str, str],
                  metadata: Mapping[str, Any]) -> Path:
    """Write :func:`parquet_bytes` atomically to ``path``."""
    return atomic_write(path, parquet_bytes(table, units, metadata))


def read_parquet(path: str | Path
                 ) -> tuple[dict[str, np.ndarray], dict[str, str], dict[str, Any]]:
    """``(columns, units, metadata)`` of a ``.parquet`` file of :func:`write_parquet`."""
    import pyarrow.parquet as pq

    t = pq.read_table(str(path))
    meta = t.schema.metadata or {}
    columns = {n: t.column(n).to_numpy() for n in t.column_names}
    units = json.loads(meta.get(b"hsvl1.units", b"{}"))
    return columns, units, json.loads(meta.get(b"hsvl1.metadata", b"{}"))


def table_parquet_bytes(rows: Sequence[Mapping[str, Any]],
                        metadata: Mapping[str, Any] | None = None) -> bytes:
    """A table of records (a campaign's ``runs.csv`` rows as Python values) as Parquet, each
    column's type inferred by pyarrow (numbers stay numbers, ``None`` is null)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrow = pa.Table.from_pylist([dict(r) for r in rows])
    if metadata:
        arrow = arrow.replace_schema_metadata({"hsvl1.metadata": _metadata_text(metadata)})
    buf = io.BytesIO()
    pq.write_table(arrow, buf, compression="zstd")
    return buf.getvalue()


def parquet_beside_csv(directory: Path) -> list[Path]:
    """A ``.parquet`` copy of every ``*.csv`` table in ``directory`` (a campaign's ``runs.csv``,
    ``judgment_sensitivity.csv``, ...), read by :func:`pyarrow.csv.read_csv`: the columns typed
    (integers, floats, strings; an empty cell null), the values exactly those of the CSV text.

    Returns
    -------
    list of Path
        The files written.
    """
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    written = []
    for path in sorted(directory.glob("*.csv")):
        table = pacsv.read_csv(path, convert_options=pacsv.ConvertOptions(
            strings_can_be_null=False))
        buf = io.BytesIO()
        pq.write_table(table, buf, compression="zstd")
        written.append(atomic_write(path.with_suffix(".parquet"), buf.getvalue()))
    return written

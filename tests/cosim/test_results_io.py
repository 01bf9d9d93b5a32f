"""The vectorized time-series writer: byte for byte what ``numpy.savetxt`` wrote."""

from __future__ import annotations

import io

import numpy as np
import pytest

from cosim.common.types import RunResult, RunSpec
from cosim.study.results_io import format_rows, timeseries_csv

#: Values whose text is easy to get wrong: signed zeros, the %g switch to exponents (1e-5,
#: 1e-4, 1e12, 1e16), rounding at the 12th digit, integers, subnormals, extremes, non-finite.
TRICKY = [0.0, -0.0, 1.0, -1.0, 3.0, 1e-5, -1e-5, 1e-4, 9.99999999999e-5, 0.1, 1 / 3, 2 / 3,
          123456789012.0, 1234567890123.0, 999999999999.5, 1e12, 1e16, -1e16, 1.5e300,
          5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 29999.0, 300.0, 0.01 * 7,
          np.nan, np.inf, -np.inf, 0.5, 2.5, 1.0000000000005, 7.0e-17]


def _savetxt(table: np.ndarray, fmts: list[str]) -> str:
    buf = io.StringIO()
    np.savetxt(buf, table, fmt=fmts, delimiter=",")
    return buf.getvalue()


def test_format_rows_is_savetxt_on_tricky_values():
    vals = np.array(TRICKY)
    table = np.column_stack([vals, vals[::-1], -vals, vals * 1e-3])
    fmts = ["%.10g", "%.12g", "%.12g", "%.12g"]
    assert format_rows(table, fmts) == _savetxt(table, fmts)


def test_format_rows_is_savetxt_on_random_values():
    rng = np.random.default_rng(14)
    table = rng.standard_normal((500, 6)) * 10.0 ** rng.integers(-20, 20, (500, 6))
    fmts = ["%.10g"] + ["%.12g"] * 5
    assert format_rows(table, fmts) == _savetxt(table, fmts)


def test_format_rows_empty_and_bad_shape():
    assert format_rows(np.zeros((0, 3)), ["%.12g"] * 3) == ""
    with pytest.raises(ValueError, match="3 column"):
        format_rows(np.zeros((2, 2)), ["%.12g"] * 3)
    with pytest.raises(ValueError, match="got shape"):
        format_rows(np.zeros(3), ["%.12g"] * 3)


def _old_timeseries_csv(result: RunResult, cols: list[str]) -> str:
    """The earlier writer (np.column_stack + np.savetxt), for the comparison."""
    idx = [result.names.index(c) for c in cols]
    table = np.column_stack([result.time] + [result.data[:, i] for i in idx]) + 0.0
    buf = io.StringIO()
    buf.write(",".join(f'"{c}"' for c in ["time"] + cols) + "\n")
    np.savetxt(buf, table, fmt=["%.10g"] + ["%.12g"] * len(cols), delimiter=",")
    return buf.getvalue()


def test_timeseries_csv_is_the_old_writer_and_has_no_negative_zero():
    names = ("V", "V_ref", "gamma", "gamma_ref", "theta", "q", "h", "alpha", "Phi", "delta_e",
             "Phi_c", "delta_e_c", "other")
    rng = np.random.default_rng(3)
    data = rng.standard_normal((41, len(names))) * 1e3
    data[:, 2] = -0.0
    data[5, :] = TRICKY[:len(names)]
    res = RunResult(RunSpec("x.ssp", "I", "augmented", t_end=0.4), "ok",
                    time=np.arange(41) * 0.01, names=names, data=data)
    text = timeseries_csv(res)
    header, units, body = text.split("\n", 2)
    # the units row (x.ssp cannot be read: no declared unit, time in s) after the header
    assert units == '"s"' + ',""' * 12
    assert f"{header}\n{body}" == _old_timeseries_csv(res, list(names[:12]))
    assert "-0," not in text and ",-0\n" not in text
    full = timeseries_csv(res, full=True)
    header, units, body = full.split("\n", 2)
    assert f"{header}\n{body}" == _old_timeseries_csv(res, list(names))
    empty = RunResult(res.spec, "error", names=names, data=np.zeros((0, len(names))))
    assert timeseries_csv(empty).count("\n") == 2


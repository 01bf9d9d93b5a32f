"""The pure delay-margin search (cosim.study.envelope.delay_margin.search) with fake predicates."""

from __future__ import annotations

import pytest

from cosim.common.types import ConfigError
from cosim.study.envelope.delay_margin import Bracket, search


def _threshold(margins: dict[str, int | None], calls: list[int] | None = None):
    def lost(batch):
        if calls is not None:
            calls.append(len(batch))
        return [margins[c] is not None and n >= margins[c] for c, n in batch]
    return lost


@pytest.mark.parametrize("arity", [1, 2, 3])
def test_every_threshold_is_found_and_bracketed(arity):
    truth = {f"c{m}": m for m in range(0, 51)}
    truth["never"] = None
    out = search(list(truth), 50, _threshold(truth), arity=arity)
    for c, m in truth.items():
        b = out[c]
        assert b.done and b.margin == m and b.monotone
        if m is None:
            assert b.seen[50] is False  # the limit itself was run and stays
        else:
            assert b.seen[m] is True
            if m > 0:
                assert b.seen[m - 1] is False  # margin - 1 step was run and stays


def test_levels_run_all_open_cells_together_and_bisection_is_logarithmic():
    calls: list[int] = []
    truth = {"a": 7, "b": 33}
    out = search(list(truth), 50, _threshold(truth, calls), arity=1)
    assert calls[0] == 2  # one level: both cells at once
    assert all(b.runs <= 6 for b in out.values())  # ceil(log2(52))
    calls.clear()
    out2 = search(list(truth), 50, _threshold(truth, calls), arity=3)
    assert {c: b.margin for c, b in out2.items()} == truth
    assert calls[0] == 6 and len(calls) <= 3  # log4(52) levels


def test_non_monotone_answers_are_flagged_and_resolved_to_the_smallest_loss():
    def lost(batch):  # lost only in 10..19, stays again above
        return [10 <= n < 20 for _, n in batch]
    out = search(["x"], 50, lost, arity=5)
    b = out["x"]
    assert b.margin == 10 and not b.monotone and b.seen[9] is False


def test_bad_arguments_are_one_line_config_errors():
    with pytest.raises(ConfigError, match="arity"):
        search(["a"], 10, _threshold({"a": 1}), arity=0)
    with pytest.raises(ConfigError, match="limit"):
        search(["a"], -1, _threshold({"a": 1}))
    with pytest.raises(ConfigError, match="duplicate"):
        search(["a", "a"], 10, _threshold({"a": 1}))
    with pytest.raises(ConfigError, match="answers"):
        search(["a"], 10, lambda batch: [])


def test_bracket_limit_zero():
    b = Bracket(0)
    assert b.candidates(2) == [0]
    b.update({0: False})
    assert b.done and b.margin is None

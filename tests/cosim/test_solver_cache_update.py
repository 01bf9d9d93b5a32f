"""The committed ``hsvl1/data/solver_cache.toml`` is what :mod:`cosim.study.solver_cache_update`
writes now: a stale file fails here, not silently in the speed of a run."""

from __future__ import annotations

import pytest

from hsvl1 import solver_cache


def _bytes(record: dict) -> dict:
    return {kind: {k: v.tobytes() for k, v in table.items()} for kind, table in record.items()}


@pytest.mark.usefixtures("real_ssp")
def test_every_committed_initialization_hits_the_committed_cache_bit_for_bit():
    """Solved afresh now, every problem of the committed runs' initializations is in the file
    with the very same bits (else: ``python -m cosim.study.solver_cache_update``)."""
    from cosim.study.solver_cache_update import record_all

    fresh = record_all()
    stored = solver_cache.read(solver_cache.CACHE_FILE)
    stale = "hsvl1/data/solver_cache.toml is stale: python -m cosim.study.solver_cache_update"
    assert _bytes(fresh) == _bytes(stored), stale
    assert all(fresh[kind] for kind in solver_cache.KINDS)

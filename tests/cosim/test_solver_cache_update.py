"""The committed ``hsvl1/data/solver_cache.toml`` is what :mod:`cosim.study.solver_cache_update`
writes now: a stale file fails here, not silently in the speed of a run.

"What it writes now" is: the same problems (keys: the problem's bytes and the scipy/numpy versions)
with values a fresh solve reproduces to round-off. Bit for bit only on a CPU like the one that
recorded the file: OpenBLAS picks its kernels by CPU, and ``place_poles``/``expm`` differ in the
last bits between machines (measured: 1.3e-15 relative on an AMD EPYC against the recording
machine). That is the cache's point: every host uses the recorded bits, so the committed results
do not depend on the machine (docs/benchmarks.md, "Unpack cache and solver cache")."""

from __future__ import annotations

import numpy as np
import pytest

from hsvl1 import solver_cache

#: Relative agreement of a fresh solve with the stored value (round-off of another CPU's BLAS).
ROUND_OFF = 1e-13


@pytest.mark.usefixtures("real_ssp")
def test_every_committed_initialization_hits_the_committed_cache():
    """Solved afresh now, every problem of the committed runs' initializations is in the file,
    and nothing else is, with the value a fresh solve gives to round-off (else: ``python -m
    cosim.study.solver_cache_update``)."""
    from cosim.study.solver_cache_update import record_all

    fresh = record_all()
    stored = solver_cache.read(solver_cache.CACHE_FILE)
    stale = "hsvl1/data/solver_cache.toml is stale: python -m cosim.study.solver_cache_update"
    assert {k: set(t) for k, t in fresh.items()} == {k: set(t) for k, t in stored.items()}, stale
    assert all(fresh[kind] for kind in solver_cache.KINDS)
    for kind, table in fresh.items():
        for key, value in table.items():
            scale = max(float(np.max(np.abs(stored[kind][key]))), 1.0)
            assert np.max(np.abs(value - stored[kind][key])) <= ROUND_OFF * scale, (kind, key)

"""Property-based robustness test (Hypothesis) of every FMU, one subprocess per FMU.

The properties and strategies are in :mod:`fuzz_worker`: random parameters, inputs (including nan,
inf and huge values) and step sizes; no call may return ``fmi2Fatal`` except an initialization
failure that names a parameter; the process must survive. Running each FMU's batch in its own
process turns a crash (segmentation fault, heap corruption, abort) into a failed test with its exit
signal instead of killing pytest. ``MAX_EXAMPLES`` is modest to keep ``tests/interop`` under two
minutes; the run is derandomized, so a failure reproduces with
``python tests/interop/fuzz_worker.py MODEL MAX_EXAMPLES``.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from interop_common import HERE, MODELS, ROOT

MAX_EXAMPLES = 40


@pytest.fixture(scope="module")
def fuzz_runs(built) -> dict[str, subprocess.CompletedProcess]:
    """All six batches, run in parallel."""
    procs = {m: subprocess.Popen([sys.executable, str(HERE / "fuzz_worker.py"), m,
                                  str(MAX_EXAMPLES)], cwd=ROOT, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True) for m in MODELS}
    out = {}
    for m, p in procs.items():
        stdout, stderr = p.communicate(timeout=600)
        out[m] = subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr)
    return out


@pytest.mark.parametrize("model", MODELS)
def test_random_inputs_parameters_and_steps_never_fatal(fuzz_runs, model):
    proc = fuzz_runs[model]
    assert proc.returncode >= 0, (f"{model}: the process died with signal {-proc.returncode}\n"
                                  f"{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
    assert proc.returncode == 0, f"{model}:\n{proc.stdout[-2000:]}\n{proc.stderr[-6000:]}"

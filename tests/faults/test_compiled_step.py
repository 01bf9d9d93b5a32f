"""The master's compiled macro step (:mod:`cosim.engine._fmi_step`) against the Python
step of each unit: the same run bit for bit, the same report of a failing call, and the Python step
where the compiled one is not built or not used (Jacobi)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from _input_helpers import SSP, fmu_members, ssp_with_fmu  # noqa: E402

from cosim.engine import fmi
from cosim.study import api

ROOT = Path(__file__).resolve().parent.parent.parent


def _run(compiled: bool, scenario: str = "VI", controller: str = "augmented-sat",
         t_end: float = 3.0, scheme: str = "gauss-seidel"):
    specs, _ = api.plan([scenario], [controller], t_end=t_end, ssp=SSP, scheme=scheme)
    old = fmi.COMPILED_STEP
    fmi.COMPILED_STEP = compiled
    try:
        return fmi.run(specs[0])
    finally:
        fmi.COMPILED_STEP = old


def test_the_compiled_step_is_used_and_gives_the_python_steps_run(monkeypatch):
    python = _run(False)
    calls = []
    real = fmi.FmuUnit.stepper
    monkeypatch.setattr(fmi.FmuUnit, "stepper",
                        lambda self, *a: calls.append(self.name) or real(self, *a))
    compiled = _run(True)
    assert calls == []                           # no per-unit Python step was built
    assert compiled.status == python.status == "ok"
    assert compiled.data.tobytes() == python.data.tobytes()
    assert compiled.names == python.names


def test_jacobi_keeps_the_python_steps(monkeypatch):
    calls = []
    real = fmi.FmuUnit.stepper
    monkeypatch.setattr(fmi.FmuUnit, "stepper",
                        lambda self, *a: calls.append(self.name) or real(self, *a))
    res = _run(True, "I", "augmented", 0.05, "jacobi")
    assert res.status == "ok" and len(calls) == 6


_SCRIPT = r"""
import hashlib, json, sys
from cosim.study import api
from cosim.engine import fmi
fmi.COMPILED_STEP = sys.argv[2] == "compiled"
if sys.argv[3] == "unbuilt":
    sys.modules["cosim.engine._fmi_step"] = None        # import fails: as if not built
specs, _ = api.plan(["I"], ["augmented"], t_end=float(sys.argv[4]), ssp=sys.argv[1])
r = fmi.run(specs[0])
print(json.dumps({"status": r.status, "message": r.message, "rows": int(r.data.shape[0]),
                  "digest": hashlib.sha256(r.data.tobytes()).hexdigest()}))
"""


def _in_process(ssp: Path, mode: str, built: str = "built", t_end: float = 0.1) -> dict:
    proc = subprocess.run([sys.executable, "-c", _SCRIPT, str(ssp), mode, built, str(t_end)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_without_the_compiled_module_the_python_steps_run_the_same():
    assert _in_process(SSP, "compiled", "unbuilt") == _in_process(SSP, "compiled")


def _slave_with(body: str) -> tuple[str, bytes]:
    module = next(m for m in fmu_members("L1Pitch")
                  if m.startswith("resources/hsvl1_slave_l1_pitch_") and m.endswith(".py"))
    core = "hsvl1_" + module.rsplit("_", 1)[1][:-3]
    return module, (f"from {core} import l1_blocks as core\n"
                    f"from {core}.fmi_adapter import BlockSlave, pin_script_globals\n"
                    "pin_script_globals(globals())\n\n\n"
                    "class L1Pitch(BlockSlave):\n    BLOCK = core.L1Pitch\n\n" + body).encode()


@pytest.mark.parametrize("call, body", [
    ("fmi2DoStep", "    def do_step(self, current_time, step_size):\n"
                   "        if current_time >= 0.025:\n            return False\n"
                   "        return super().do_step(current_time, step_size)\n"),
    ("fmi2SetReal", "    def set_real(self, vrs, values):\n"
                    "        if self._mode == 2 and self._stepped:\n"
                    "            raise RuntimeError('refused input at step')\n"
                    "        return super().set_real(vrs, values)\n"),
])
def test_a_failing_call_is_reported_as_the_python_step_reports_it(tmp_path, call, body):
    member, text = _slave_with(body)
    ssp = ssp_with_fmu(tmp_path, "L1Pitch", {member: text})
    compiled = _in_process(ssp, "compiled")
    python = _in_process(ssp, "python")
    assert compiled == python
    assert compiled["status"] == "error" and "L1Pitch" in compiled["message"]
    assert call in compiled["message"], compiled["message"]

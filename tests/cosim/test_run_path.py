"""One run's path from ``cosim/run.py`` to ``fmi2DoStep``, measured (cosim/README.md, "One run's
path"): at most six calls from one module into another.

The command line runs one short FMI run in a subprocess, as a user types it (a local matrix
batch: its forked child included). In that child a profile function (``sys.setprofile``, set by an
``os.register_at_fork`` hook) records the Python stack at the first call of a unit's ``do_step``:
the FMU's Python slave, which PythonFMU calls from inside ``fmi2DoStep`` on the same thread, so the
frames below it are those of the master at the moment it called ``fmi2DoStep``. The frames from
``cosim/run.py`` down are grouped by module; the calls across modules are the changes of module
plus the one call from the loop into the compiled macro step (``MacroStep.step``, native code: no
Python frame), which must be the only thing between the loop and the unit.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: At most half of the path's calls across modules before this bound was set (ten by the same
#: count, eleven with the call into fmi2DoStep; cosim/README.md, "One run's path").
MAX_HOPS = 6

_PROBE = """\
import json, os, runpy, sys
out, argv = sys.argv[1], sys.argv[2:]

def record(frame, event, arg):
    if event != "call" or frame.f_code.co_name != "do_step":
        return
    sys.setprofile(None)
    stack = []
    while frame is not None:
        stack.append((frame.f_code.co_filename, frame.f_code.co_name))
        frame = frame.f_back
    with open(out, "w") as f:
        json.dump(stack[::-1], f)

os.register_at_fork(after_in_child=lambda: sys.setprofile(record))
sys.argv = ["cosim/run.py", *argv]
runpy.run_path("cosim/run.py", run_name="__main__")
"""


def _module(filename: str) -> str:
    """``cosim/engine/schedule.py`` for a file of this checkout, else the file name."""
    path = Path(filename)
    return str(path.resolve().relative_to(ROOT)) if path.is_absolute() and ROOT in \
        path.resolve().parents else filename


def test_one_runs_path_to_fmi2dostep_takes_at_most_six_calls_across_modules(build_dir,
                                                                              tmp_path):
    import cosim.engine._fmi_step  # noqa: F401 - the path counted is that of the compiled step

    stack_file = tmp_path / "stack.json"
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, str(stack_file), "run", "--scenarios", "I",
         "--controllers", "baseline", "--t-end", "0.05", "--no-plots",
         "--out", str(tmp_path / "out")],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    frames = [(_module(f), fn) for f, fn in json.loads(stack_file.read_text())]
    start = next(i for i, (m, _) in enumerate(frames) if m == "cosim/run.py")
    *master, unit = frames[start:]
    shown = " -> ".join(f"{m}:{fn}" for m, fn in master)
    assert not unit[0].startswith("cosim/"), f"not a unit's do_step: {unit} after {shown}"
    modules = [m for i, (m, _) in enumerate(master) if i == 0 or master[i - 1][0] != m]
    hops = len(modules) - 1 + 1  # + the call into cosim/engine/_fmi_step.pyx
    assert hops <= MAX_HOPS, f"{hops} calls across modules: {' -> '.join(modules)}"
    assert master[-1] == ("cosim/engine/schedule.py", "run_loop"), (
        f"a Python frame between the loop and the compiled step: {shown}")

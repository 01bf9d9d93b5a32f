"""A host Python that lacks what a unit needs gets one sentence naming the requirement, through the
FMI logger, at ``fmi2Instantiate`` (``hsvl1.host``; docs/hosts.md, "What a host needs").

The hosts are the machine's base interpreters run with ``-I -S`` (no site-packages: no numpy, no
scipy, no fmpy) driving the FMUs through :mod:`bare_host` (ctypes only): CPython 3.11 without numpy,
where the unit that needs nothing (``TransportDelay``) runs and every other unit names numpy, and
CPython 3.10 (when the machine has it), where every unit names the Python range. With logging off
PythonFMU drops the message: the host sees a NULL instance and nothing else (the documented
limit).
"""

from __future__ import annotations

import json
import subprocess
import zipfile
from pathlib import Path

import pytest
from host_envs import find_python
from interop_common import HERE, ROOT

from unitdecl import unit_by_name
from unitdecl.host import host_requirements

UNITS = unit_by_name(ROOT / "components")
FMUS = ROOT / "build" / "fmus"


def _bare(python: str, model: str, tmp: Path, logging_on: bool = True, steps: int = 50) -> dict:
    unzipped = tmp / model
    if not unzipped.exists():
        with zipfile.ZipFile(FMUS / f"{model}.fmu") as z:
            z.extractall(unzipped)
    proc = subprocess.run([python, "-I", "-S", str(HERE / "bare_host.py"), str(unzipped),
                           str(steps), "1" if logging_on else "0"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def _python(version: str) -> str:
    exe = find_python(version)
    if exe is None:
        pytest.skip(f"no python{version} on this machine")
    return exe


@pytest.fixture(scope="module")
def unzip_dir(built, tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("bare")


@pytest.mark.parametrize("model", sorted(UNITS))
def test_a_host_without_numpy_gets_the_sentence_or_runs(unzip_dir, model):
    python = _python("3.11")
    req = host_requirements(UNITS[model])
    got = _bare(python, model, unzip_dir)
    if "numpy" in req["packages"]:
        assert not got["instantiated"]
        [(status, text)] = got["messages"]
        assert status == 4  # fmi2Fatal, PythonFMU's status for a failed instantiation
        sentence = (f"{model} needs numpy{req['packages']['numpy']} importable in the host's "
                    f"Python, and CPython 3.11.")
        assert sentence in text and text.rstrip("\")'").endswith("cannot find it."), text
        off = _bare(python, model, unzip_dir, logging_on=False)
        assert off == {"instantiated": False, "messages": [], "statuses": [], "outputs": {}}
    else:  # declares no package: runs on the bare interpreter, every call fmi2OK
        assert got["instantiated"] and got["messages"] == [], got
        assert got["statuses"] == [0] * 6 and got["outputs"]


@pytest.mark.parametrize("model", sorted(UNITS))
def test_a_python_older_than_the_range_gets_the_sentence(unzip_dir, model):
    python = _python("3.10")
    got = _bare(python, model, unzip_dir)
    assert not got["instantiated"]
    [(status, text)] = got["messages"]
    spec = host_requirements(UNITS[model])["python"]
    assert status == 4 and f"{model} needs CPython {spec} in the host, which runs CPython 3.10." \
        in text, text
    assert "tomllib" not in text

"""Separate, cached Python environments for third-party hosts installed from PyPI.

cofmupy 1.0.0 pins an older fmpy (0.3.20) than the project's (0.3.32), so it cannot share ``.venv``;
fmu-manipulation-toolbox gets its own environment too, so that neither host's dependencies can
change the other or the project's. The plain fmpy hosts without scipy (``noscipy``: what the units
need at run time and nothing else, docs/hosts.md) are the same for CPython 3.11, 3.12 and 3.13
(``noscipy``, ``noscipy-py312``, ``noscipy-py313``: the 3.11-built FMUs in other Pythons), with
the numpy of the project's venv so that the solver cache's keys are the venv's. Each environment
is created on first use with the base interpreter of the running Python (``python3.11 -m venv``;
the ``INTERPRETERS`` entry's CPython for the others) under ``build/host-envs/<name>/`` and
reused by later sessions: a marker file holds the exact requirements it was installed with, so a
changed pin rebuilds it, and an interrupted installation (no marker) is discarded and redone. A lock
file serializes concurrent sessions. Installing needs access to PyPI (about 3 minutes for cofmupy,
which brings pandas, scikit-learn and streamlit; seconds for fmu-manipulation-toolbox).
"""

from __future__ import annotations

import fcntl
import importlib.metadata
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HOST_ENVS = ROOT / "build" / "host-envs"

#: environment name -> exact requirements (versions checked against the registry's package list)
_NO_SCIPY = (f"numpy=={importlib.metadata.version('numpy')}", "fmpy==0.3.32")
REQUIREMENTS: dict[str, tuple[str, ...]] = {
    "cofmupy": ("cofmupy==1.0.0",),
    "fmutool": ("fmu-manipulation-toolbox==2.0",),
    "noscipy": _NO_SCIPY,
    "noscipy-py312": _NO_SCIPY,
    "noscipy-py313": _NO_SCIPY,
}
#: environment name -> the CPython version it is made with (default: :func:`base_python`)
INTERPRETERS: dict[str, str] = {"noscipy-py312": "3.12", "noscipy-py313": "3.13"}

MARKER = ".hsvl1-host-env"
INSTALL_TIMEOUT_S = 1200


class HostEnvError(RuntimeError):
    """An environment could not be created or installed; the message says which and why."""


def base_python() -> str:
    """The interpreter to create environments with: ``python3.11`` on PATH, else the base
    interpreter of the running Python (the one its ``.venv`` was made from)."""
    found = shutil.which(f"python{sys.version_info.major}.{sys.version_info.minor}")
    return found or getattr(sys, "_base_executable", sys.executable)


def find_python(version: str) -> str | None:
    """A working ``python<version>``: under ``~/.pyenv/versions`` (``$PYENV_ROOT``), else on
    PATH (a pyenv shim there may name a version that is not installed: each candidate must run);
    ``None`` when there is none."""
    pyenv = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    candidates = [str(p) for p in sorted(pyenv.glob(f"{version}.*/bin/python{version}"))[::-1]]
    candidates += [p for p in [shutil.which(f"python{version}")] if p]
    for exe in candidates:
        try:
            ok = subprocess.run([exe, "-c", "pass"], capture_output=True, timeout=60)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if ok.returncode == 0:
            return exe
    return None


def env_python(name: str) -> str | None:
    """The interpreter environment ``name`` is made with, ``None`` when this machine lacks it."""
    version = INTERPRETERS.get(name)
    return base_python() if version is None else find_python(version)


def _run(cmd: list[str], what: str) -> None:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=INSTALL_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise HostEnvError(f"{what}: no result after {INSTALL_TIMEOUT_S} s") from None
    if proc.returncode != 0:
        tail = (proc.stdout[-2000:] + proc.stderr[-3000:]).strip()
        raise HostEnvError(f"{what} failed (exit {proc.returncode}):\n{tail}")


def ensure_env(name: str) -> Path:
    """The ``bin/`` directory of host environment ``name``, created and installed if needed.

    Raises
    ------
    KeyError
        For an unknown environment name.
    HostEnvError
        If the interpreter is missing, or ``venv`` or ``pip install`` fails (the message carries
        the tail of their output).
    """
    requirements = REQUIREMENTS[name]
    python = env_python(name)
    if python is None:
        raise HostEnvError(f"{name}: no python{INTERPRETERS[name]} on this machine")
    env = HOST_ENVS / name
    wanted = "\n".join(requirements) + "\n"
    HOST_ENVS.mkdir(parents=True, exist_ok=True)
    with open(HOST_ENVS / f".{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        marker = env / MARKER
        if marker.is_file() and marker.read_text() == wanted and (env / "bin" / "python").exists():
            return env / "bin"
        if env.exists():
            shutil.rmtree(env)
        _run([python, "-m", "venv", str(env)], f"creating the {name} environment")
        pip = [str(env / "bin" / "python"), "-m", "pip", "install", "--disable-pip-version-check",
               "--no-input", "-q"]
        _run(pip + list(requirements), f"pip install {' '.join(requirements)} into {env}")
        marker.write_text(wanted)
        return env / "bin"


def host_environment() -> dict[str, str]:
    """``os.environ`` without the variables that would leak the project's ``.venv`` into a host
    environment's interpreter."""
    env = dict(os.environ)
    for var in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV"):
        env.pop(var, None)
    return env

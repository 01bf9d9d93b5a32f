"""Small helpers for the input-fault tests: run the CLI in a subprocess, make corrupted copies of
the project's SSP and of the FMUs inside it, check the outcome.

Every outcome is also checked against the output model: :func:`assert_clean` runs
:func:`harness.check_output_dir` (the consistency check shared with the output-fault tests) on the
``--out`` of a run that wrote results, and asserts that a refused batch (exit 2) left none.
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RUN = ROOT / "cosim" / "run.py"
SSP = ROOT / "build" / "HypersonicL1.ssp"
#: The documented exit statuses of ``cosim/run.py`` (cosim/README.md).
DOCUMENTED = (0, 1, 2, 130)

Edit = bytes | Callable[[bytes], bytes] | None


def run_cli(*args: str, timeout: float = 240, env: Mapping[str, str] | None = None
            ) -> subprocess.CompletedProcess:
    """``python cosim/run.py ARGS`` from the repository root (plots off is up to the caller)."""
    full_env = dict(os.environ)
    if env:
        full_env.update(env)
    return subprocess.run([sys.executable, str(RUN), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=full_env)


def short_run(out: Path, *args: str, t_end: str = "0.05", **kw) -> subprocess.CompletedProcess:
    """One short run of scenario I, augmented, no plots, into ``out``, plus ``args``.

    The returned process carries ``out_dir`` (checked by :func:`assert_clean`).
    """
    proc = run_cli("--scenarios", "I", "--controllers", "augmented", "--no-plots",
                   "--t-end", t_end, "--out", str(out), *args, **kw)
    proc.out_dir = Path(out)  # type: ignore[attr-defined]
    return proc


def rezip(data: bytes, edits: Mapping[str, Edit]) -> bytes:
    """A zip archive ``data`` with members replaced (bytes), transformed (callable) or removed
    (``None``)."""
    src = zipfile.ZipFile(io.BytesIO(data))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            edit = edits.get(item.filename, ...)
            if edit is None:
                continue
            body = src.read(item.filename)
            if callable(edit):
                body = edit(body)
            elif isinstance(edit, bytes):
                body = edit
            dst.writestr(item.filename, body)
    return buf.getvalue()


def ssp_with_fmu(tmp: Path, model: str, edits: Mapping[str, Edit] | None = None,
                 fmu_bytes: bytes | None = None, name: str = "variant.ssp") -> Path:
    """A copy of the project's SSP whose ``resources/<model>.fmu`` is edited (or replaced)."""
    member = f"resources/{model}.fmu"

    def change(fmu: bytes) -> bytes:
        return fmu_bytes if fmu_bytes is not None else rezip(fmu, edits or {})

    out = tmp / name
    out.write_bytes(rezip(SSP.read_bytes(), {member: change}))
    return out


def fmu_members(model: str) -> list[str]:
    """Member names of ``resources/<model>.fmu`` in the project's SSP."""
    with zipfile.ZipFile(SSP) as z:
        fmu = z.read(f"resources/{model}.fmu")
    return zipfile.ZipFile(io.BytesIO(fmu)).namelist()


def message_lines(proc: subprocess.CompletedProcess) -> list[str]:
    """stderr lines without progress-bar redraws."""
    return [ln for ln in proc.stderr.replace("\r", "\n").splitlines() if ln.strip()]


def assert_clean(proc: subprocess.CompletedProcess, code: int, *words: str) -> str:
    """Assert the documented exit ``code`` (never a signal), no traceback, and one stderr line
    holding every one of ``words``; return that line."""
    detail = f"\nexit {proc.returncode}\nstderr:\n{proc.stderr[-3000:]}"
    assert proc.returncode in DOCUMENTED, "undocumented exit status" + detail
    assert proc.returncode == code, detail
    assert "Traceback" not in proc.stderr, detail
    hits = [ln for ln in message_lines(proc) if all(w in ln for w in words)]
    assert hits, f"no line naming {words}" + detail
    out = getattr(proc, "out_dir", None)
    if out is not None:
        if proc.returncode == 2:        # refused up front: nothing written, nothing staged
            if out.is_dir():
                assert not any(out.iterdir()), f"{out} written by a refused batch"
            if out.parent.is_dir():
                assert not [p for p in out.parent.iterdir()
                            if p.name.startswith(f".{out.name}.")], "lock or staging left"
        elif proc.returncode in (0, 1):
            from harness import check_output_dir

            check_output_dir(out)
    return hits[0]

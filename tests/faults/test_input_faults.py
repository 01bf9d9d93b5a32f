"""Bad input and faulty units, through the CLI in subprocesses (items 2, 3, 4).

Every case asserts the documented exit status (0, 1, 2, 130, never a signal), no Python traceback
on stderr, and one stderr line naming the cause (component, variable, value, allowed range; or the
unit, the FMI call, the time and the signal). Horizons are a few steps.

Faulty FMUs are copies of the project's ``build/HypersonicL1.ssp`` with one FMU changed (its slave
script replaced, its binary truncated, the archive damaged), made in a temporary directory.
"""

from __future__ import annotations

import io
import sys
import time
import zipfile
from pathlib import Path

import pytest
from _input_helpers import (  # noqa: E402
    SSP,
    assert_clean,
    fmu_members,
    run_cli,
    short_run,
    ssp_with_fmu,
)


@pytest.fixture(scope="module", autouse=True)
def _built(request: pytest.FixtureRequest) -> None:
    """The project's SSP, (re)built once (tests/cosim's ``real_ssp`` does the same)."""
    import subprocess

    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, str(root / "build_fmus.py")], cwd=root,
                          capture_output=True, text=True)
    if proc.returncode != 0 or not SSP.exists():
        pytest.fail(f"build_fmus.py failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")


# -- values refused before anything runs: exit 2, one line naming variable, value and range --------

BAD_VALUES = [
    # (arguments, words the message must hold)
    (["--set", "HypersonicVehicle.m=-300"], ["HypersonicVehicle.m", "-300", "> 0"]),
    (["--set", "HypersonicVehicle.Iyy=0"], ["HypersonicVehicle.Iyy", "= 0", "> 0"]),
    (["--set", "L1Pitch.k=nan"], ["L1Pitch.k", "nan", "not finite", "> 0"]),
    (["--set", "L1Velocity.omega_0=inf"], ["L1Velocity.omega_0", "inf", "not finite"]),
    (["--set", "L1Pitch.A_m=1"], ["L1Pitch.A_m", "= 1", "< 0"]),
    (["--set", "L1FlightPath.omega_f=-2"], ["L1FlightPath.omega_f", "-2", "> 0"]),
    (["--set", "ReferenceGenerator.eps_c1=0"], ["ReferenceGenerator.eps_c1", "> 0"]),
    (["--set", "HypersonicVehicle.substeps=0"], ["HypersonicVehicle.substeps", "= 0",
                                                  "[1, 2147483647]"]),
    (["--set", "HypersonicVehicle.substeps=1.5"], ["HypersonicVehicle.substeps", "1.5",
                                                    "Integer expected"]),
    (["--set", "HypersonicVehicle.substeps=1e20"], ["HypersonicVehicle.substeps",
                                                     "32 bits"]),
    (["--set", "HypersonicVehicle.Phi_effectiveness=1.5"],
     ["HypersonicVehicle.Phi_effectiveness", "1.5", "(0, 1]"]),
    (["--set", "HypersonicVehicle.mass_loss_fraction=1"],
     ["HypersonicVehicle.mass_loss_fraction", "[0, 1)"]),
    (["--set", "HypersonicVehicle.aero_sigma=-0.1"], ["HypersonicVehicle.aero_sigma", ">= 0"]),
    (["--set", "HypersonicVehicle.reduced_control=2"], ["HypersonicVehicle.reduced_control",
                                                         "Boolean expected"]),
    (["--set", "L1Pitch.A_m=true"], ["L1Pitch.A_m", "True", "not a Boolean"]),
    (["--set", "HypersonicVehicle.m=heavy"], ["HypersonicVehicle.m=heavy", "not a number"]),
    (["--set", "BaselineController.Phi_a=0.1"], ["BaselineController.Phi_a", "connected",
                                                  "L1Velocity.Phi_a"]),
    (["--set", "HypersonicVehicle.Phi_c=0.2"], ["HypersonicVehicle.Phi_c", "connected"]),
    (["--set", "HypersonicVehicle.seed=7", "--seed", "1"], ["HypersonicVehicle.seed=7",
                                                             "--seed 1", "conflicts"]),
    (["--seed", "4294967296"], ["--seed", "HypersonicVehicle.seed", "4294967296", "32 bits"]),
    (["--seed", "-1"], ["--seed", "HypersonicVehicle.seed", "-1", "[0, 2147483647]"]),
    (["--t-end", "inf"], ["--t-end inf", "(0, 10000]"]),
    (["--t-end", "nan"], ["--t-end nan", "(0, 10000]"]),
    (["--t-end", "0"], ["--t-end 0", "(0, 10000]"]),
    (["--t-end", "-5"], ["--t-end -5", "(0, 10000]"]),
    (["--t-end", "1e8"], ["--t-end 1", "(0, 10000]"]),
    (["--t-end", "0.015"], ["0.015", "not a multiple of the step"]),
    (["--scenarios", "I,I"], ["--scenarios", "I is given twice"]),
    (["--controllers", "augmented,augmented"], ["--controllers", "augmented is given twice"]),
]


@pytest.mark.parametrize("args, words", BAD_VALUES,
                         ids=[" ".join(a) for a, _ in BAD_VALUES])
def test_bad_value_refused_up_front(tmp_path: Path, args: list[str], words: list[str]):
    out = tmp_path / "out"
    t0 = time.perf_counter()
    proc = short_run(out, *args)
    assert_clean(proc, 2, "error:", *words)
    assert len([ln for ln in proc.stderr.splitlines() if ln.strip()]) == 1, proc.stderr
    assert time.perf_counter() - t0 < 60
    assert not (out / "metrics.csv").exists()  # nothing was simulated or written


def test_monte_carlo_seed_range_checked_for_the_last_seed(tmp_path: Path):
    proc = run_cli("--monte-carlo", "3", "--seed", "2147483646", "--scenarios", "II",
                   "--no-plots", "--t-end", "0.05", "--out", str(tmp_path / "o"))
    assert_clean(proc, 2, "--monte-carlo", "2147483648", "32 bits")


def test_direct_engine_checks_the_same_bounds(tmp_path: Path):
    proc = short_run(tmp_path / "o", "--engine", "direct", "--set", "HypersonicVehicle.m=-300")
    assert_clean(proc, 2, "HypersonicVehicle.m", "-300", "> 0")


# -- --out and --scheduler: found before simulating ------------------------------------------------

def test_out_is_a_file(tmp_path: Path):
    f = tmp_path / "afile"
    f.write_text("x")
    assert_clean(short_run(f), 2, "--out", "afile", "is a file")


def test_out_below_a_file(tmp_path: Path):
    f = tmp_path / "afile"
    f.write_text("x")
    assert_clean(short_run(f / "sub" / "dir"), 2, "--out", "afile", "is a file")


def test_out_unwritable(tmp_path: Path):
    ro = Path("/proc/hsvl1-no-such-place/out")  # /proc refuses new entries even for root
    assert_clean(short_run(ro), 2, "--out", "cannot write in /proc")


def test_unreachable_scheduler_fails_fast(tmp_path: Path):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.perf_counter()
    proc = short_run(tmp_path / "o", "--scheduler", f"tcp://127.0.0.1:{port}")
    assert_clean(proc, 2, "--scheduler", f"127.0.0.1:{port}", "cannot connect")
    assert time.perf_counter() - t0 < 20


def test_malformed_scheduler_address(tmp_path: Path):
    assert_clean(short_run(tmp_path / "o", "--scheduler", "no-port-here"), 2,
                 "--scheduler", "expected tcp://HOST:PORT")


# -- corrupted inputs ------------------------------------------------------------------------------

def test_truncated_ssp_is_reported_as_a_corrupt_archive(tmp_path: Path):
    data = SSP.read_bytes()
    bad = tmp_path / "trunc.ssp"
    bad.write_bytes(data[:len(data) // 2])
    line = assert_clean(short_run(tmp_path / "o", "--ssp", str(bad)), 2, "trunc.ssp", "corrupt")
    assert "malformed XML" not in line


def test_broken_fmu_inside_ssp_is_named_by_its_ssp_name(tmp_path: Path):
    ssp = ssp_with_fmu(tmp_path, "L1Pitch", fmu_bytes=b"PK\x03\x04 not an archive")
    line = assert_clean(short_run(tmp_path / "o", "--ssp", str(ssp)), 2,
                        "variant.ssp", "resources/L1Pitch.fmu", "component L1Pitch", "corrupt")
    assert "hsvl1-ssp-" not in line  # not the temporary extraction path


def test_damaged_member_of_an_fmu(tmp_path: Path):
    with zipfile.ZipFile(SSP) as z:
        fmu = bytearray(z.read("resources/L1Pitch.fmu"))
    mid = len(fmu) // 2
    fmu[mid:mid + 64] = bytes(64)
    ssp = ssp_with_fmu(tmp_path, "L1Pitch", fmu_bytes=bytes(fmu))
    assert_clean(short_run(tmp_path / "o", "--ssp", str(ssp)), 2, "resources/L1Pitch.fmu",
                 "corrupt")


# -- failing and crashing units: exit 1, the unit's own reason, the batch goes on ------------------

def _slave_module() -> str:
    """The L1Pitch slave module's per-build name (``resources/slavemodule.txt``)."""
    with zipfile.ZipFile(SSP) as z, \
            zipfile.ZipFile(io.BytesIO(z.read("resources/L1Pitch.fmu"))) as f:
        return f.read("resources/slavemodule.txt").decode().strip()


_MODULE = _slave_module()                       # hsvl1_slave_l1_pitch_<hash>
_SLAVE = f"resources/{_MODULE}.py"
_CORE = "hsvl1_" + _MODULE.rsplit("_", 1)[1]    # the bundled core of the same build
_CRASHING_SLAVE = f'''import os, signal
from {_CORE} import l1_blocks as core
from {_CORE}.fmi_adapter import BlockSlave, pin_script_globals

pin_script_globals(globals())


class L1Pitch(BlockSlave):
    BLOCK = core.L1Pitch

    def do_step(self, current_time, step_size):
        if current_time >= 0.025:  # the step at t = 0.03 s
            os.kill(os.getpid(), signal.SIGSEGV)
        return super().do_step(current_time, step_size)
'''.encode()


@pytest.fixture(scope="module")
def crashing_ssp(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The project's SSP with an L1Pitch whose slave kills its process with SIGSEGV at 0.03 s."""
    assert _SLAVE in fmu_members("L1Pitch")
    return ssp_with_fmu(tmp_path_factory.mktemp("crash"), "L1Pitch", {_SLAVE: _CRASHING_SLAVE})


def test_crashing_unit_single_run(tmp_path: Path, crashing_ssp: Path):
    proc = short_run(tmp_path / "o", "--ssp", str(crashing_ssp))
    assert_clean(proc, 1, "I_augmented: error", "L1Pitch", "SIGSEGV", "fmi2DoStep",
                 "t = 0.03 s")


def test_crashing_unit_does_not_take_the_batch_down(tmp_path: Path, crashing_ssp: Path):
    proc = run_cli("--scenarios", "I", "--controllers", "baseline,augmented", "--no-plots",
                   "--t-end", "0.05", "--workers", "2", "--ssp", str(crashing_ssp),
                   "--out", str(tmp_path / "o"))
    assert_clean(proc, 1, "I_augmented: error", "L1Pitch", "SIGSEGV", "fmi2DoStep")
    assert_clean(proc, 1, "I_baseline: ok")  # the baseline has no L1Pitch and finishes


def test_truncated_fmu_binary_is_that_runs_error(tmp_path: Path):
    so = next(m for m in fmu_members("L1Pitch") if m.startswith("binaries/linux64/"))
    ssp = ssp_with_fmu(tmp_path, "L1Pitch", {so: lambda b: b[:len(b) // 3]})
    assert_clean(short_run(tmp_path / "o", "--ssp", str(ssp)), 1, "I_augmented: error",
                 "L1Pitch", "FMU binary")


def test_broken_slave_script_names_the_unit_and_the_reason(tmp_path: Path):
    ssp = ssp_with_fmu(tmp_path, "L1Pitch",
                       {_SLAVE: b"raise RuntimeError('slave script is broken')\n"})
    line = assert_clean(short_run(tmp_path / "o", "--ssp", str(ssp)), 1, "I_augmented: error",
                        "L1Pitch", "slave script is broken", "fmi2Instantiate")
    assert "unknown error" not in line


@pytest.mark.parametrize("engine", ["fmi", "direct"])
@pytest.mark.parametrize("setting, words", [
    # each value is inside its declared range; only the vehicle's own checks know better
    ("HypersonicVehicle.Phi_min=1.5", ["Phi_max", "must exceed Phi_min"]),
    ("HypersonicVehicle.V_init=100", ["no trim exists", "V_init=100.0"]),
])
def test_unit_refusing_a_parameter_set_names_its_reason(tmp_path: Path, engine: str,
                                                        setting: str, words: list[str]):
    proc = short_run(tmp_path / "o", "--engine", engine, "--set", setting)
    line = assert_clean(proc, 1, "I_augmented: error", "HypersonicVehicle", *words)
    assert "PyObject_CallMethod" not in line
    if engine == "fmi":
        assert "fmi2" in line  # the FMI call that failed


@pytest.mark.parametrize("target, value, words", [
    ("L1Pitch.k", float("nan"), ["L1Pitch: parameter k must be finite", "fmi2GetReal"]),
    ("HypersonicVehicle.m", -300.0, ["HypersonicVehicle: parameter m must be > 0", "fmi2"]),
])
def test_api_values_past_validation_give_the_units_first_error(target: str, value: float,
                                                               words: list[str]):
    """Through the API (no CLI validation), the run's message is the failing unit's own first
    error, attributed to it, with the FMI call; never PythonFMU's generic text alone."""
    from cosim.common.types import RunSpec
    from cosim.runner.execution import execute

    spec = RunSpec(ssp=str(SSP), scenario="I", controller="augmented",
                   start_values={target: value}, t_end=0.05)
    (res,) = execute([spec], progress=False)
    assert res.status == "error"
    for w in words:
        assert w in res.message, res.message
    assert "PyObject_CallMethod" not in res.message
    unit = target.split(".")[0]
    assert any(m.startswith(f"{unit} [error]") for m in res.fmu_messages), res.fmu_messages


def test_unit_exiting_its_process_is_that_runs_error(tmp_path: Path):
    script = _CRASHING_SLAVE.replace(b"os.kill(os.getpid(), signal.SIGSEGV)", b"os._exit(3)")
    ssp = ssp_with_fmu(tmp_path, "L1Pitch", {_SLAVE: script})
    assert_clean(short_run(tmp_path / "o", "--ssp", str(ssp)), 1, "I_augmented: error",
                 "L1Pitch", "exited with status 3", "fmi2DoStep", "t = 0.03 s")


# -- the declared bounds reach the model descriptions, and the build checks them -------------------

def test_model_descriptions_declare_the_bounds():
    from fmpy import read_model_description

    with zipfile.ZipFile(SSP) as z:
        md = read_model_description(io.BytesIO(z.read("resources/HypersonicVehicle.fmu")))
    v = {x.name: x for x in md.modelVariables}
    assert float(v["m"].min) == sys.float_info.min and v["m"].max is None
    assert (v["substeps"].min, v["substeps"].max) == ("1", "2147483647")
    assert (float(v["Phi_effectiveness"].min), float(v["Phi_effectiveness"].max)) == \
        (sys.float_info.min, 1.0)
    assert v["reduced_control"].min is None


def test_build_check_flags_a_bound_that_differs_from_the_declaration():
    import xml.etree.ElementTree as ET

    import build_fmus
    from hsvl1.block import POSITIVE, Variable

    var = Variable("m", "slug/ft", "mass", 300.0, min=POSITIVE)
    good = ET.fromstring(f'<ScalarVariable name="m"><Real start="300" min="{POSITIVE!r}"/>'
                         '</ScalarVariable>')
    assert build_fmus._check_bounds("X", good, var) == []
    for xml in ('<ScalarVariable name="m"><Real start="300"/></ScalarVariable>',
                '<ScalarVariable name="m"><Real start="300" min="0.0"/></ScalarVariable>',
                f'<ScalarVariable name="m"><Real min="{POSITIVE!r}" max="1"/></ScalarVariable>'):
        problems = build_fmus._check_bounds("X", ET.fromstring(xml), var)
        assert problems and "X: m" in problems[0], xml


def test_variable_refuses_a_start_outside_its_bounds():
    from hsvl1.block import Variable

    with pytest.raises(ValueError, match="outside"):
        Variable("k", "-", "gain", -1.0, min=0.0)
    with pytest.raises(ValueError, match="min"):
        Variable("k", "-", "gain", 0.5, min=1.0, max=0.0)


def test_breadcrumb_survives_in_the_parent():
    """What a child writes into the breadcrumb is what the parent reads after the child died."""
    import os
    import signal

    from cosim.common.types import RunSpec
    from cosim.engine import breadcrumb
    from cosim.runner.isolation import crash_message

    crumb = breadcrumb.fresh()
    assert crumb.read() == (None, None, -1)
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        crumb.mark("BaselineController", "fmi2SetupExperiment")
        crumb.ints[0] = breadcrumb.where(crumb.unit_id("L1Velocity"), "fmi2GetReal")
        crumb.ints[2] = 41
        os.kill(os.getpid(), signal.SIGKILL)
    os.waitpid(pid, 0)
    assert crumb.read() == ("L1Velocity", "fmi2GetReal", 41)
    spec = RunSpec(ssp="x.ssp", scenario="I", controller="augmented")
    assert crash_message(spec, crumb, "was killed") == \
        "L1Velocity: the run's process was killed in fmi2GetReal at t = 0.41 s"


def test_ctrl_c_during_an_isolated_run_exits_130(tmp_path: Path):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) while the run's child is
    stepping: exit 130, no traceback, and no child left behind."""
    import os
    import signal
    import subprocess

    from _input_helpers import ROOT, RUN

    proc = subprocess.Popen([sys.executable, str(RUN), "--scenarios", "I", "--controllers",
                             "augmented", "--no-plots", "--t-end", "300", "--progress",
                             "--out", str(tmp_path / "o")], cwd=ROOT, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    seen = ""
    deadline = time.monotonic() + 120
    while "step/s" not in seen and time.monotonic() < deadline:  # the child is stepping
        seen += proc.stderr.read(64) if proc.stderr else ""
    os.killpg(proc.pid, signal.SIGINT)
    rest = proc.communicate(timeout=60)[1]
    err = seen + rest
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err
    assert "interrupted" in err
    with pytest.raises(ProcessLookupError):
        os.killpg(proc.pid, 0)  # the whole group (parent and run child) is gone


def test_child_ending_without_a_result_is_that_runs_error(monkeypatch: pytest.MonkeyPatch):
    """A child that leaves through SystemExit (no result written) becomes an error result."""
    import cosim.engine.dispatch
    from cosim.common.types import RunSpec
    from cosim.runner.isolation import run_isolated

    def leave(spec, progress=None):
        raise SystemExit(5)

    monkeypatch.setattr(cosim.engine.dispatch, "run_one", leave)  # inherited by the forked child
    spec = RunSpec(ssp=str(SSP), scenario="I", controller="augmented", t_end=0.05,
                   engine="direct")
    res = run_isolated(spec)
    assert res.status == "error"
    assert "exited with status 70 without a result" in res.message


def test_shipped_ssp_is_checked_against_its_digest(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch):
    import hashlib
    import tempfile

    from cosim.runner.cluster import _materialize

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    data = b"ssp bytes"
    good = hashlib.sha256(data).hexdigest()
    path = Path(_materialize(data, good, "/somewhere/x.ssp"))
    assert path.read_bytes() == data and path.name.endswith("-x.ssp")
    with pytest.raises(ValueError, match="checksum mismatch"):
        _materialize(b"other bytes", hashlib.sha256(b"third").hexdigest(), "y.ssp")

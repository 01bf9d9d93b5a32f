"""An open component set: the master names no model, derives the execution order from
the SSD and the units' timing, runs the TransportDelay system and an FMU that is not the
project's, unchanged."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim.common.types import ConfigError, Envelope, RunSpec
from cosim.engine import direct, fmi
from cosim.engine.schedule import UnitInfo, build_schedule, execution_order
from cosim.study import api
from cosim.study.scenarios import ScenarioError, load_scenarios
from cosim.system import declarations
from cosim.system.ssp import (
    Component,
    Connection,
    SSPError,
    SystemDescription,
    load_system,
    parse_ssd,
    write_ssd,
)

ROOT = Path(__file__).resolve().parent.parent.parent
FMU_SRC = Path(__file__).resolve().parent / "fmu_src"
DELAY_SSP = ROOT / "build" / "HypersonicL1Delay.ssp"
L1 = ("L1Velocity", "L1FlightPath", "L1Pitch")
ALL_ON = {f"HypersonicVehicle.{k}": True for k in ("aero_uncertainty", "input_disturbance",
                                                     "parametric_variation", "reduced_control")}
ENGINES = {"fmi": fmi, "direct": direct}
#: The execution order docs/spec.md, section 6 prescribes for the project's system (the order the
#: master
#: kept by hand before the order was derived): the derived order must reproduce it.
SPEC_ORDER = ("ReferenceGenerator", "L1Velocity", "L1FlightPath", "L1Pitch", "BaselineController",
              "HypersonicVehicle")


def project_models() -> list[str]:
    """Model names of the project's units, discovered from their folders (never listed here)."""
    return sorted(p.parent.name for p in (ROOT / "components").glob("*/unit.toml"))


def assert_same(plain, other):
    """Every signal of ``plain`` is in ``other`` with the very same doubles."""
    assert plain.status == other.status == "ok", (plain.message, other.message)
    assert np.array_equal(plain.time, other.time)
    for n in plain.names:
        assert np.array_equal(plain.signal(n), other.signal(n)), n


# -- the master names no model -------------------------------------------------------------------

def test_cosim_sources_name_no_model():
    models = project_models()
    assert len(models) >= 7 and "TransportDelay" in models
    pattern = re.compile(r"\b(" + "|".join(models) + r")\b")
    generic = [p for d in ("", "common", "system", "engine", "runner", "batch", "cli")
               for p in sorted((ROOT / "cosim" / d).glob("*.py"))]
    assert len(generic) > 20
    hits = [f"{p.name}:{i}" for p in generic
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert hits == []


def _system(names, timing, conns):
    comps = tuple(Component(n, f"resources/{n}.fmu", Path(f"/x/{n}.fmu"), n,
                            timing=timing.get(n, ""))
                  for n in names)
    return SystemDescription("t", Path("/x/t.ssd"), comps,
                             tuple(Connection(a, "y", b, "u") for a, b in conns))


def test_derived_order_is_spec_order_of_the_project(real_ssp):
    system, infos = fmi.describe(str(real_ssp))
    timing = {n: i.timing for n, i in infos.items()}
    assert [n for n, t in timing.items() if t == "continuous"] == ["HypersonicVehicle"]
    assert tuple(execution_order(system, timing)) == SPEC_ORDER
    base = system.without(L1)
    assert execution_order(base, timing) == [n for n in SPEC_ORDER if n not in L1]
    d_system, d_infos = direct.describe(str(real_ssp))
    assert {n: i.timing for n, i in d_infos.items()} == timing  # unit.toml agrees with the FMUs


def test_order_topological_ties_by_listing_cycles_cut_continuous_last():
    # listing order: P (continuous), C, B, A; wiring A -> B -> C, P feeds everyone
    s = _system(["P", "C", "B", "A"], {"P": "continuous"},
                [("A", "B"), ("B", "C"), ("P", "A"), ("P", "B"), ("P", "C"), ("C", "P")])
    t = {"P": "continuous", "A": "sampled", "B": "sampled", "C": "sampled"}
    assert execution_order(s, t) == ["A", "B", "C", "P"]
    # no edges among the sampled units: SSD listing order
    s2 = _system(["P", "C", "B", "A"], {}, [("P", "A"), ("C", "P")])
    assert execution_order(s2, t) == ["C", "B", "A", "P"]
    # a cycle B <-> C (algebraic loop) is cut at the first in listing order
    s3 = _system(["C", "B", "A"], {}, [("B", "C"), ("C", "B"), ("A", "C")])
    assert execution_order(s3, {"A": "sampled", "B": "sampled", "C": "sampled"}) == ["A", "C", "B"]
    # an explicit order still wins for those it names
    assert execution_order(s, t, ("C",)) == ["C", "A", "B", "P"]


def test_a_link_must_run_before_its_consumers():
    s = _system(["A", "B"], {}, [("A", "B")])
    infos = {"A": UnitInfo("A", "A", (), (), ("y",), link=True),
             "B": UnitInfo("B", "B", ("u",), (0.0,), ())}
    build_schedule(s, infos)
    with pytest.raises(ConfigError, match="link component A must run before B"):
        build_schedule(s, infos, ("B", "A"))
    with pytest.raises(ConfigError, match="a link component must be sampled"):
        UnitInfo("A", "A", (), (), ("y",), timing="continuous", link=True)


# -- where the timing comes from -----------------------------------------------------------------

def _model_description(path: Path, vendor: str) -> Path:
    path.write_text('<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" modelName="M">'
                    f'{vendor}<ModelVariables/></fmiModelDescription>')
    return path


def test_fmu_timing_from_the_vendor_annotation(tmp_path: Path):
    tool = ('<VendorAnnotations><Tool name="other"/>'
            '<Tool name="hypersonic-l1-cosim">{}</Tool></VendorAnnotations>')
    md = _model_description(tmp_path / "a.xml", tool.format('<Unit timing="continuous"/>'))
    assert declarations.fmu_timing(md) == "continuous"
    assert declarations.fmu_timing(_model_description(tmp_path / "b.xml", "")) == ""
    for bad in ('<Unit timing="fast"/>', ""):
        md = _model_description(tmp_path / "c.xml", tool.format(bad))
        with pytest.raises(ConfigError, match="no Unit timing"):
            declarations.fmu_timing(md)
    (tmp_path / "d.xml").write_text("<not xml")
    with pytest.raises(ConfigError, match="cannot read"):
        declarations.fmu_timing(tmp_path / "d.xml")


def test_timing_resolution_and_conflict():
    c = Component("X", "resources/X.fmu", Path("/x"), "X")
    assert declarations.resolve_timing(c, "", "w") == "sampled"            # neither: sampled
    assert declarations.resolve_timing(replace(c, timing="continuous"), "", "w") == "continuous"
    assert declarations.resolve_timing(c, "continuous", "w") == "continuous"
    with pytest.raises(ConfigError, match="continuous by its unit but sampled by the SSD"):
        declarations.resolve_timing(replace(c, timing="sampled"), "continuous", "w")


def test_ssd_annotation_is_parsed_written_and_checked(tmp_path: Path):
    comps = (Component("A", "resources/A.fmu", tmp_path / "resources" / "A.fmu", "A",
                       timing="continuous"),
             Component("B", "resources/B.fmu", tmp_path / "resources" / "B.fmu", "B", link=True))
    path = tmp_path / "s.ssd"
    write_ssd(SystemDescription("s", path, comps, ()), path)
    back = load_system(path, require_fmus=False)
    assert [(c.timing, c.link) for c in back.components] == [("continuous", False), ("", True)]
    text = path.read_text().replace('role="link"', 'role="wire"')
    with pytest.raises(SSPError, match="role must be link, got 'wire'"):
        parse_ssd(text, root=tmp_path, require_fmus=False)
    text = path.read_text().replace('timing="continuous"', 'timing="often"')
    with pytest.raises(SSPError, match="timing must be sampled or continuous, got 'often'"):
        parse_ssd(text, root=tmp_path, require_fmus=False)


def test_unit_declarations_are_checked(tmp_path: Path, monkeypatch):
    folder = tmp_path / "Foo"
    folder.mkdir()
    monkeypatch.setenv(declarations.UNIT_PATH_ENV, str(tmp_path))
    for text, msg in (('model = "Bar"\ncore = "m:C"\n', "differs from the folder name"),
                      ('model = "Foo"\ncore = "m"\n', 'core must be "module:Class"'),
                      ('model = "Foo"\ncore = "m:C"\ntiming = "x"\n', "timing must be"),
                      ('model = "Foo"\ncore = [\n', "cannot read the unit declaration")):
        (folder / "unit.toml").write_text(text)
        declarations._read_declaration.cache_clear()
        with pytest.raises(ConfigError, match=re.escape(msg)):
            declarations.find_declaration("Foo")
    declarations._read_declaration.cache_clear()
    with pytest.raises(ConfigError, match="no unit.toml for model 'Nobody'"):
        declarations.core_target("Nobody")
    with pytest.raises(ConfigError, match="cannot load nowhere_module:C for Foo"):
        declarations.import_core("nowhere_module:C", "Foo")
    with pytest.raises(ConfigError, match="has MODEL_NAME 'CommandRelay', expected 'Foo'"):
        declarations.import_core(f"{FMU_SRC / 'byo_relay.py'}:CommandRelay", "Foo")


# -- the envelope and the random switches are data -----------------------------------------------

def test_envelope_and_switches_come_from_scenarios_toml(tmp_path: Path, real_ssp):
    book = load_scenarios()
    assert [c.signal for c in book.envelope.checks] == ["HypersonicVehicle.alpha",
                                                        "HypersonicVehicle.V"]
    assert book.envelope.limit("HypersonicVehicle.alpha") == 20.0
    assert book.envelope.checks[1].label == "|V - V_ref|"
    # the types read no file
    assert RunSpec(ssp="x", scenario="I", controller="c").envelope == Envelope()
    specs, _ = api.plan(["I"], ["baseline"], t_end=1.0, ssp=real_ssp)
    assert specs[0].envelope == book.envelope                                    # plan gives it
    assert "HypersonicVehicle.aero_uncertainty" in book.random_switches
    text = (ROOT / "cosim" / "study" / "scenarios.toml").read_text()
    for old, new, msg in (("limit = 2000.0", "limit = -1", "must be a number > 0"),
                          ('unit = "ft/s"', 'unti = "ft/s"', "unknown key(s) unti"),
                          ('signal = "HypersonicVehicle.V"', 'signal = "V"',
                           "is not Component.variable")):
        bad = tmp_path / f"s{len(msg)}.toml"
        bad.write_text(text.replace(old, new, 1))
        with pytest.raises(ScenarioError, match=re.escape(msg)):
            load_scenarios(bad)


def test_envelope_check_on_a_missing_variable_is_refused(real_ssp):
    env = Envelope((replace(load_scenarios().envelope.checks[0], signal="HypersonicVehicle.nope"),))
    spec = RunSpec(ssp=str(real_ssp), scenario="I", controller="x", t_end=0.1, engine="direct",
                   envelope=env)
    with pytest.raises(ConfigError, match="HypersonicVehicle has no output or calculated "
                                          "parameter 'nope'"):
        direct.run(spec)


# -- TransportDelay: the second system ------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("engine", ["fmi", "direct"])
def test_delay_zero_reproduces_the_plain_system_bit_for_bit(real_ssp, engine, scheme):
    assert DELAY_SSP.is_file()
    for drop in ((), L1):
        common = dict(scenario="VI", controller="x", drop=drop, t_end=4.0, scheme=scheme,
                      engine=engine, start_values=ALL_ON)
        plain = ENGINES[engine].run(RunSpec(ssp=str(real_ssp), **common))
        common["start_values"] = {**ALL_ON, "TransportDelay.delay": 0.0}
        delayed = ENGINES[engine].run(RunSpec(ssp=str(DELAY_SSP), **common))
        assert_same(plain, delayed)
        assert set(delayed.names) - set(plain.names) == {"Phi_c_delayed", "delta_e_c_delayed"}


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_delay_shifts_the_commands_by_exactly_n_steps(real_ssp, scheme):
    n = 5
    spec = RunSpec(ssp=str(DELAY_SSP), scenario="I", controller="x", t_end=3.0, scheme=scheme,
                   start_values={"TransportDelay.delay": n * 0.01})
    results = [ENGINES[e].run(replace(spec, engine=e)) for e in ENGINES]
    assert_same(*results)                                 # the engines agree bit for bit
    r = results[0]
    # logged rows: Gauss-Seidel y(t_k) = u(t_k - n T_s); Jacobi adds its one step of exchange
    # delay, the same as the vehicle has without the delay unit (the link adds none of its own)
    lag = n + (scheme == "jacobi")
    for cmd in ("Phi_c", "delta_e_c"):
        u, y = r.signal(cmd), r.signal(f"{cmd}_delayed")
        assert np.array_equal(y[lag:-1], u[:-1 - lag])
        assert np.all(y[:lag] == y[0])                    # before t = delay: the initial command
        assert scheme == "jacobi" or y[0] == u[0]
        assert not np.array_equal(u[:-1 - lag], u[lag:-1])  # the commands do move
    # the vehicle sees the delayed commands: the run differs from delay 0
    zero = fmi.run(replace(spec, start_values={"TransportDelay.delay": 0.0}))
    assert not np.array_equal(zero.signal("q"), r.signal("q"))


@pytest.mark.slow
def test_delay_system_runs_through_the_cli(real_ssp, run_cli, tmp_path: Path):
    args = ("--scenarios", "V", "--controllers", "augmented", "--t-end", "2", "--no-plots",
            "--workers", "1")
    plain = run_cli(*args, "--out", str(tmp_path / "plain"))
    delayed = run_cli(*args, "--out", str(tmp_path / "delay"), "--ssp", str(DELAY_SSP),
                      "--set", "TransportDelay.delay=0")
    assert plain.returncode == 0 and delayed.returncode == 0, delayed.stderr[-2000:]
    for name in ("metrics.csv", "timeseries/V_augmented.csv"):
        a = (tmp_path / "plain" / name).read_text()
        b = (tmp_path / "delay" / name).read_text()
        assert a == b and len(a) > 100, name
    bad = run_cli(*args, "--out", str(tmp_path / "bad"), "--ssp", str(DELAY_SSP),
                  "--set", "TransportDelay.delay=0.015")
    assert bad.returncode != 0
    assert "not a multiple of the sample period" in bad.stderr + _read_messages(tmp_path / "bad")


def _read_messages(out: Path) -> str:
    """Run messages written by a failed batch (metrics.csv status and the run metadata)."""
    return "".join(p.read_text() for p in out.rglob("*") if p.is_file()
                   and p.suffix in (".json", ".csv", ".md"))


# -- bring your own FMU ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def relay_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``CommandRelay.fmu``, a unit that is not the project's, built from a test-only slave."""
    out = tmp_path_factory.mktemp("byo")
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f",
                    str(FMU_SRC / "cosimtest_fmu_CommandRelay.py"),
                    str(FMU_SRC / "hsvl1_cosimtest_adapter.py"), str(FMU_SRC / "byo_relay.py"),
                    "-d", str(out)], check=True, capture_output=True, cwd=out)
    return out / "CommandRelay.fmu"


def _byo_system(real_ssp: Path, relay: Path, root: Path) -> Path:
    """The project's system with the relay between the baseline controller and the vehicle,
    as a bare SSD beside copies of the FMUs."""
    plain = load_system(real_ssp)
    res = root / "resources"
    res.mkdir(parents=True, exist_ok=True)
    comps = []
    for c in plain.components:
        (res / f"{c.model_name}.fmu").write_bytes(c.path.read_bytes())
        comps.append(replace(c, path=res / f"{c.model_name}.fmu"))
    (res / "CommandRelay.fmu").write_bytes(relay.read_bytes())
    comps.append(Component("Relay", "resources/CommandRelay.fmu", res / "CommandRelay.fmu",
                           "CommandRelay"))
    conns = [k for k in plain.connections if k.end_element != "HypersonicVehicle"]
    conns += [Connection("BaselineController", "Phi_c", "Relay", "u_Phi"),
              Connection("BaselineController", "delta_e_c", "Relay", "u_de"),
              Connection("Relay", "y_Phi", "HypersonicVehicle", "Phi_c"),
              Connection("Relay", "y_de", "HypersonicVehicle", "delta_e_c")]
    ssd = root / "SystemStructure.ssd"
    write_ssd(SystemDescription("BYO", ssd, tuple(comps), tuple(conns), plain.default_experiment),
              ssd)
    return ssd


def test_bring_your_own_fmu_runs_unchanged(real_ssp, relay_fmu, tmp_path: Path):
    ssd = _byo_system(real_ssp, relay_fmu, tmp_path)
    system, infos = fmi.describe(str(ssd))
    assert infos["Relay"].timing == "sampled"            # no annotation: sampled
    assert execution_order(system, {n: i.timing for n, i in infos.items()})[-2:] == [
        "Relay", "HypersonicVehicle"]
    common = dict(scenario="III", controller="x", t_end=3.0,
                  start_values={"HypersonicVehicle.input_disturbance": True})
    plain = fmi.run(RunSpec(ssp=str(real_ssp), **common))
    byo = fmi.run(RunSpec(ssp=str(ssd), **common))
    assert_same(plain, byo)                              # gain 1: a pass-through, bit for bit
    blocks = {"CommandRelay": f"{FMU_SRC / 'byo_relay.py'}:CommandRelay"}
    half = RunSpec(ssp=str(ssd), **{**common, "start_values": {
        **common["start_values"], "Relay.gain": 0.5}}, blocks=blocks)
    via_fmi, own = fmi.run(half), direct.run(replace(half, engine="direct"))
    assert_same(via_fmi, own)                                # the direct engine runs it too
    assert np.array_equal(via_fmi.signal("y_Phi")[:-1], 0.5 * via_fmi.signal("Phi_c")[:-1])
    assert not np.array_equal(via_fmi.signal("V"), plain.signal("V"))
    with pytest.raises(ConfigError, match="no unit.toml for model 'CommandRelay'"):
        direct.run(replace(half, blocks={}, engine="direct"))


@pytest.mark.slow
def test_cli_runs_a_bring_your_own_system(real_ssp, relay_fmu, run_cli, tmp_path: Path):
    ssd = _byo_system(real_ssp, relay_fmu, tmp_path / "sys")
    proc = run_cli("--ssp", str(ssd), "--scenarios", "I", "--controllers", "augmented",
                   "--t-end", "1", "--no-plots", "--workers", "1", "--out", str(tmp_path / "o"),
                   "--set", "Relay.gain=1.0")
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = list(csv.DictReader((tmp_path / "o" / "metrics.csv").open()))
    assert rows and all(r["status"] == "ok" for r in rows)


# -- the Python API and the console script ---------------------------------------------------------

def test_api_run_returns_the_engines_arrays_and_metrics(real_ssp):
    from cosim.study import api
    from cosim.study.metrics import run_metrics

    sim = api.run("V", "augmented", t_end=2.0, ssp=real_ssp, engine="direct")
    spec = api.plan(["V"], ["augmented"], t_end=2.0, ssp=real_ssp, engine="direct")[0][0]
    ref = direct.run(spec)
    assert sim.status == "ok" and sim.time[-1] == pytest.approx(2.0)
    assert np.array_equal(sim["time"], ref.time)
    for n in ref.names:
        assert np.array_equal(sim[n], ref.signal(n)), n
    assert sim.metrics == {(r.variable, r.metric): r.value for r in run_metrics(ref)}
    table = sim.as_structured()
    assert table.dtype.names[0] == "time" and np.array_equal(table["V"], sim["V"])


@pytest.mark.parametrize("kwargs, msg", [
    ({"scenario": "IX"}, "unknown scenario 'IX'"),
    ({"controller": "fancy"}, "unknown controller 'fancy'"),
    ({"engine": "gpu"}, "engine 'gpu' is not one of fmi, direct"),
    ({"scheme": "newton"}, "scheme 'newton' is not one of"),
    ({"t_end": 0.015}, "not a multiple of the step"),
    ({"ssp": "nowhere.ssp"}, "nowhere.ssp: no such SSP file"),
    ({"overrides": {"HypersonicVehicle.nope": 1.0}}, "has no settable variable 'nope'"),
])
def test_api_refuses_bad_input_in_one_line(real_ssp, kwargs, msg):
    from cosim.study import api

    kwargs = {"ssp": real_ssp, "t_end": 1.0, **kwargs}
    with pytest.raises(ValueError) as info:
        api.run(**kwargs)
    assert msg in str(info.value) and "\n" not in str(info.value)


def test_console_script_is_the_cli(real_ssp, tmp_path: Path):
    exe = Path(sys.executable).parent / "hsvl1-cosim"
    assert exe.is_file(), "reinstall the project (make venv): [project.scripts] hsvl1-cosim"
    bad = subprocess.run([str(exe), "--scenarios", "IX", "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "unknown scenario 'IX'" in bad.stderr
    ok = subprocess.run([str(exe), "--scenarios", "I", "--controllers", "baseline", "--t-end",
                         "0.5", "--no-plots", "--engine", "direct", "--out", str(tmp_path / "o")],
                        capture_output=True, text=True, cwd=ROOT)
    assert ok.returncode == 0, ok.stderr[-2000:]
    assert (tmp_path / "o" / "metrics.csv").is_file()


def test_no_sys_path_edits_anywhere_in_the_project():
    """Packages are installed (make venv); the tests' two top-level scripts come from pytest's
    ``pythonpath`` setting, never from code."""
    files = [ROOT / "build_fmus.py",
             *(p for d in ("cosim", "components", "benchmarks", "tests")
               for p in sorted((ROOT / d).rglob("*.py")) if "egg-info" not in str(p))]
    pattern = re.compile(r"sys\.path\s*(\.|\[|=|\+)|PYTHONPATH\"\]\s*=")
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in files
            for i, line in enumerate(p.read_text().splitlines(), 1)
            if pattern.search(line) and "pattern" not in line]
    # the one exception: `pythonfmu build` must import the *staged* per-build copy of a unit
    # (hsvl1_<hash>), which exists only in the build's temporary stage, never installed
    assert [h.split(":")[0] for h in hits] == ["components/unitdecl/fmu_stage.py"], hits


@pytest.mark.slow
def test_benchmark_smoke_times_the_real_master_loop(real_ssp, tmp_path: Path):
    out = tmp_path / "perf.md"
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run_benchmarks.py"),
                           "--smoke", "--out", str(out)], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    text = out.read_text()
    system, infos = direct.describe(str(real_ssp))
    assert all(f"| {i.model_name} |" in text for i in infos.values())
    assert "problem" not in text and "master loop" in text
    # the whole-process runs (CLI, 1-seed campaign) and the phase table
    assert "Whole process `cosim/run.py --scenarios I" in text and "Campaign of 8 runs" in text
    assert "| **sum of the phases** |" in text and "| writing the time series" in text

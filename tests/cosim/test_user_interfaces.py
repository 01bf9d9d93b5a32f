"""The command line and the Python API without traps (issue #21): no default ``--out`` into the
committed ``results/``, the console script's own name, ``--version``, the listings, help texts,
no progress bars off a terminal; ``Simulation``'s repr, ``t_unstable``, ``units``, ``to_pandas``,
``to_mat``, ``plot``; ``plan()`` runs what the CLI runs; a relative ``ssp=`` is read like the
default; the time series' units row and the lossless binary formats."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.cli.defaults import RUNS_ROOT, fresh_out_dir
from cosim.study import api, timeseries_formats
from cosim.study.command import command_line
from cosim.study.results_io import read_timeseries, read_timeseries_units
from cosim.study.scenarios import load_scenarios
from cosim.system.ssp import SSPError

ROOT = Path(__file__).resolve().parents[2]


# -- the default --out ------------------------------------------------------------------------

def test_fresh_out_dir_is_new_and_never_results(tmp_path):
    root = tmp_path / "runs"
    first = fresh_out_dir(root, now=0.0)
    assert root.is_dir() and not first.exists() and first.parent == root
    first.mkdir()
    second = fresh_out_dir(root, now=0.0)  # the same second: a suffix, not the same directory
    assert second != first and second.name == f"{first.name}-2" and not second.exists()


def test_run_without_out_writes_a_fresh_directory_not_results(tmp_path, real_ssp):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.run([sys.executable, str(ROOT / "cosim" / "run.py"), "--ssp", str(real_ssp),
                           "--scenarios", "I", "--controllers", "augmented", "--t-end", "0.5",
                           "--no-plots", "--engine", "direct"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    made = list((tmp_path / RUNS_ROOT).iterdir())
    assert len(made) == 1 and (made[0] / "metrics.csv").is_file()
    assert str(made[0].relative_to(tmp_path)) in proc.stderr.splitlines()[-1]
    assert not (tmp_path / "results").exists()
    # stderr is not a terminal here: no carriage-return redraws of a progress bar
    assert "\r" not in proc.stderr


def test_a_refused_run_without_out_creates_nothing(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "cosim" / "run.py"), "--scenarios", "IX"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "unknown scenario 'IX'" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_the_defaults_of_out_are_none_everywhere():
    parser = command_line().parser()
    for argv in (["run"], ["campaign", "--seeds", "2"], ["envelope"]):
        assert parser.parse_args(argv).out is None, argv


# -- names, version, help, listings -----------------------------------------------------------

def test_console_script_is_named_hsvl1_cosim_and_has_a_version():
    exe = Path(sys.executable).parent / "hsvl1-cosim"
    proc = subprocess.run([str(exe), "--version"], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    from importlib.metadata import version

    assert proc.stdout.strip() == f"hsvl1-cosim {version('hypersonic-l1-cosim')}"
    bad = subprocess.run([str(exe), "run", "--bogus"], capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and bad.stderr.startswith("hsvl1-cosim run: error:"), bad.stderr


def test_every_option_has_a_help_text():
    parser = command_line().parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, p in sub.choices.items():
        for action in p._actions:
            if action.help == "==SUPPRESS==" or action.dest == "help":
                continue
            assert action.help, f"{name} {action.option_strings or action.dest}: no help"


def test_list_scenarios_names_every_scenario_and_configuration(run_cli):
    proc = run_cli("--list-scenarios")
    assert proc.returncode == 0, proc.stderr
    book = load_scenarios()
    lines = proc.stdout.splitlines()
    for key in book.scenarios:
        assert any(ln.split()[:1] == [key] for ln in lines), key
    for key in book.controllers:
        assert any(ln.split()[:1] == [key] for ln in lines), key
    assert run_cli("scenarios").stdout == proc.stdout


def test_list_parameters_gives_units_and_ranges(run_cli, real_ssp):
    proc = run_cli("parameters", "--ssp", str(real_ssp))
    assert proc.returncode == 0, proc.stderr
    rows = {ln.split()[0]: ln for ln in proc.stdout.splitlines()[1:] if ln.strip()}
    assert "L1Pitch.k" in rows and "HypersonicVehicle.Phi_fault_time" in rows
    assert " s " in rows["HypersonicVehicle.Phi_fault_time"]  # its unit
    direct = run_cli("--list-parameters", "--ssp", str(real_ssp), "--engine", "direct")
    assert direct.returncode == 0, direct.stderr
    assert {ln.split()[0] for ln in direct.stdout.splitlines()[1:] if ln.strip()} \
        >= {"L1Pitch.k", "HypersonicVehicle.Phi_fault_time"}
    bad = run_cli("parameters", "--ssp", "no/such.ssp")
    assert bad.returncode == 2 and "no such SSP file" in bad.stderr


def test_no_progress_is_accepted_by_run_and_campaign():
    parser = command_line().parser()
    assert parser.parse_args(["run", "--no-progress"]).no_progress
    assert parser.parse_args(["campaign", "--seeds", "2", "--no-progress"]).no_progress
    assert parser.parse_args(["envelope", "--no-progress"]).no_progress


def test_bad_format_is_one_line(run_cli, tmp_path):
    proc = run_cli("--format", "csv,xlsx", "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("cosim/run.py: error: --format 'xlsx' is not one of csv, mat, "
                                   "parquet")


# -- the API ----------------------------------------------------------------------------------

def test_plan_defaults_to_every_configuration_as_the_cli(real_ssp):
    specs, options = api.plan("I", t_end=0.1, ssp=real_ssp)
    assert options["controllers"] == list(load_scenarios().controllers)
    assert len(specs) == len(load_scenarios().controllers)


def test_relative_ssp_is_read_like_the_default(tmp_path, monkeypatch, real_ssp):
    monkeypatch.chdir(tmp_path)  # not the checkout: build/... is found there as the default is
    rel = Path("build") / "HypersonicL1.ssp"
    assert api.resolve_ssp(rel).resolve() == real_ssp.resolve()
    assert api.resolve_ssp(None).resolve() == real_ssp.resolve()
    with pytest.raises(SSPError, match=r"nowhere\.ssp: no such SSP file \(looked at "):
        api.resolve_ssp("nowhere.ssp")


@pytest.fixture(scope="module")
def sim(real_ssp) -> api.Simulation:
    return api.run("V", "baseline", t_end=0.5, ssp=real_ssp, engine="direct")


def test_simulation_repr_is_one_short_line(sim):
    text = repr(sim)
    assert "\n" not in text and len(text) < 400, text
    assert text.startswith("<Simulation V_baseline: ok, holds; t = 0 .. 0.5 s, 51 samples")


def test_simulation_units_and_t_unstable(sim):
    assert sim.t_unstable is None and sim.t_unstable == sim.result.t_unstable
    assert sim.units["time"] == "s" and sim.units["V"] == "ft/s"
    assert sim.units["gamma"] == "rad" and sim.units["q"] == "rad/s"
    assert set(sim.signals) <= set(sim.units)


def test_simulation_to_pandas_and_to_mat_are_lossless(sim, tmp_path):
    df = sim.to_pandas()
    assert df.index.name == "time" and np.array_equal(df.index.to_numpy(), sim.time)
    assert np.array_equal(df["gamma"].to_numpy(), sim["gamma"])
    assert df.attrs["units"]["V"] == "ft/s" and df.attrs["metadata"]["name"] == "V_baseline"
    path = sim.to_mat(tmp_path / "v.mat")
    cols, units, meta = timeseries_formats.read_mat(path)
    assert np.array_equal(cols["time"], sim.time) and np.array_equal(cols["V"], sim["V"])
    assert units["gamma"] == "rad" and meta["scenario"] == "V"


def test_simulation_plot_draws_the_reference(sim):
    fig = sim.plot("V", "gamma")
    labels = [ln.get_label() for ax in fig.axes for ln in ax.get_lines()]
    assert labels == ["$V$", "$V_{ref}$", r"$\gamma$", r"$\gamma_{ref}$"]
    assert fig.axes[1].get_ylabel() == r"$\gamma$ [deg]"
    with pytest.raises(KeyError, match="not a signal"):
        sim.plot("nope")


# -- the files --------------------------------------------------------------------------------

def test_every_format_holds_the_same_columns_units_and_metadata(run_cli, real_ssp, tmp_path):
    out = tmp_path / "o"
    proc = run_cli("--ssp", str(real_ssp), "--scenarios", "I", "--controllers", "augmented",
                   "--t-end", "0.5", "--no-plots", "--engine", "direct", "--format",
                   "csv,mat,parquet", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    ts = out / "timeseries"
    assert sorted(p.name for p in ts.iterdir()) == [
        "I_augmented.csv", "I_augmented.mat", "I_augmented.parquet"]
    csv_cols, csv_units = read_timeseries(ts / "I_augmented.csv"), \
        read_timeseries_units(ts / "I_augmented.csv")
    assert csv_units["V"] == "ft/s" and csv_units["gamma"] == "rad" and csv_units["time"] == "s"
    meta = json.loads((out / "run_metadata.json").read_text())
    run = meta["runs"][0]
    assert run["timeseries_files"] == [f"timeseries/I_augmented.{f}"
                                       for f in ("csv", "mat", "parquet")]
    assert meta["options"]["formats"] == ["csv", "mat", "parquet"]
    for reader, name in ((timeseries_formats.read_mat, "I_augmented.mat"),
                         (timeseries_formats.read_parquet, "I_augmented.parquet")):
        cols, units, record = reader(ts / name)
        assert list(cols) == list(csv_cols) and units == csv_units, name
        assert record["name"] == "I_augmented" and record["seed"] == run["seed"], name
        for c in cols:  # the CSV rounds to 12 digits, the binary files do not
            np.testing.assert_allclose(cols[c], csv_cols[c], rtol=1e-11, atol=1e-300)


def test_binary_formats_are_bit_exact():
    rng = np.random.default_rng(5)
    table = {"time": np.arange(7) * 0.01, "a.b": rng.standard_normal(7) / 3,
             "x": np.array([-0.0, 5e-324, 1e308, np.nan, np.inf, -np.inf, 1 / 3])}
    units = {"time": "s", "a.b": "rad", "x": ""}
    for dump, load in ((timeseries_formats.mat_bytes, timeseries_formats.read_mat),
                       (timeseries_formats.parquet_bytes, timeseries_formats.read_parquet)):
        import tempfile

        with tempfile.NamedTemporaryFile(suffix=".bin") as f:
            f.write(dump(table, units, {"k": [1, None]}))
            f.flush()
            cols, got_units, meta = load(f.name)
        assert list(cols) == list(table) and got_units == units and meta == {"k": [1, None]}
        for k, v in table.items():
            assert cols[k].tobytes() == v.tobytes(), (dump.__name__, k)


def test_parse_formats():
    assert timeseries_formats.parse_formats("parquet, csv,parquet") == ("parquet", "csv")
    with pytest.raises(ValueError, match="empty"):
        timeseries_formats.parse_formats(" , ")


def test_a_script_without_a_main_guard_runs_several_runs(tmp_path, real_ssp):
    script = tmp_path / "two_runs.py"
    script.write_text("from cosim.api import run\n"
                      f"a = run('I', 'baseline', t_end=0.2, ssp={str(real_ssp)!r}, "
                      "engine='direct')\n"
                      f"b = run('I', 'augmented', t_end=0.2, ssp={str(real_ssp)!r})\n"
                      "print(a.status, b.status)\n")
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0 and proc.stdout.split() == ["ok", "ok"], proc.stderr


def test_the_figure_phase_is_said_and_counted(run_cli, real_ssp, tmp_path):
    proc = run_cli("--ssp", str(real_ssp), "--scenarios", "I", "--controllers", "augmented",
                   "--t-end", "0.5", "--engine", "direct", "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert "drawing the figures of 1 run(s) ..." in lines
    import re

    assert re.fullmatch(r"1 run\(s\) in \d+\.\d s, figures \d+\.\d s; results in .*", lines[-1])
    meta = json.loads((tmp_path / "o" / "run_metadata.json").read_text())
    assert meta["batch"]["figures_wall_s"] > 0


def test_a_campaign_writes_its_tables_in_parquet_as_well(run_cli, real_ssp, tmp_path):
    import pyarrow.parquet as pq

    from cosim.study.montecarlo import read_runs_csv

    out = tmp_path / "mc"
    proc = run_cli("campaign", "--seeds", "2", "--scenarios", "II", "--controllers",
                   "baseline,augmented", "--t-end", "0.5", "--engine", "direct", "--no-plots",
                   "--ssp", str(real_ssp), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    where = out / "montecarlo"
    rows = read_runs_csv(where / "runs.csv")
    table = pq.read_table(where / "runs.parquet").to_pylist()
    assert len(table) == len(rows) == 4
    for got, want in zip(table, rows, strict=True):
        assert got["seed"] == int(want["seed"]) and got["controller"] == want["controller"]
        assert got["V_Linf"] == float(want["V_Linf"]) and got["status"] == want["status"]
    assert (where / "judgment_sensitivity.parquet").is_file()


def test_progress_forces_the_bars_on_a_pipe(run_cli, real_ssp, tmp_path):
    proc = run_cli("--ssp", str(real_ssp), "--scenarios", "I", "--controllers", "augmented",
                   "--t-end", "0.5", "--no-plots", "--engine", "direct", "--progress",
                   "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    assert "step/s" in proc.stderr or "it/s" in proc.stderr, proc.stderr
    both = run_cli("--progress", "--no-progress", "--out", str(tmp_path / "p"))
    assert both.returncode == 2 and "not allowed with argument" in both.stderr

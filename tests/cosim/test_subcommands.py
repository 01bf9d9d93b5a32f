"""The subcommands of the one parser (``hsvl1-cosim run | campaign | envelope | report``) and the
flag form beside them (``cosim/README.md``, "Command line"): each command runs, the subcommand and
its flag spelling write the same files, ``--help`` lists the commands, a bad command is one line
with exit 2."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli.commands import Command, CommandLine
from cosim.cli.parsing import UsageError
from cosim.study.command import COMMANDS, command_line
from cosim.study.montecarlo import read_runs_csv

ROOT = Path(__file__).resolve().parents[2]
NAMES = ["run", "campaign", "envelope", "report", "scenarios", "parameters", "study"]


def _one_line(proc: subprocess.CompletedProcess, code: int = 2) -> str:
    assert proc.returncode == code, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


# -- the generic plumbing, in-process ---------------------------------------------------------

def _toy() -> tuple[CommandLine, list[tuple[str, argparse.Namespace, str]]]:
    ran: list[tuple[str, argparse.Namespace, str]] = []

    def command(name: str, flag: str | None = None) -> Command:
        def add(p: argparse.ArgumentParser) -> None:
            p.add_argument("--n", type=int, default=0)
            if flag:
                p.add_argument(flag, action="store_true")

        def run(args: argparse.Namespace, prog: str) -> int:
            ran.append((name, args, prog))
            return 7
        return Command(name, f"the {name} command", add, run)

    line = CommandLine(prog="tool", description="A tool.", default="go",
                       commands=[command("go"), command("far", "--far")],
                       flags={"--far": "far"})
    return line, ran


def test_both_spellings_reach_the_same_command_with_their_message_prefix():
    line, ran = _toy()
    assert line.spelled([]) == (["go"], "tool")
    assert line.spelled(["--n", "2"]) == (["go", "--n", "2"], "tool")
    assert line.spelled(["--n", "2", "--far"]) == (["far", "--n", "2", "--far"], "tool --far")
    assert line.spelled(["far", "--n", "2"]) == (["far", "--n", "2"], "tool far")
    assert line.main(["--n", "3", "--far"]) == 7 and line.main(["far", "--n", "3"]) == 7
    (a, flag_args, flag_prog), (b, sub_args, sub_prog) = ran
    assert a == b == "far" and flag_args.n == sub_args.n == 3
    assert (flag_prog, sub_prog) == ("tool --far", "tool far")


def test_bad_command_or_option_is_a_usage_error(capsys):
    line, ran = _toy()
    with pytest.raises(UsageError, match="invalid choice: 'nope'"):
        line.parse(["nope"])
    assert line.main(["go", "--bogus"]) == 2 and not ran
    assert capsys.readouterr().err == "tool go: error: unrecognized arguments: --bogus\n"


def test_the_study_registers_six_commands_and_run_is_the_default():
    assert [c.name for c in COMMANDS] == NAMES
    line = command_line()
    assert line.default == "run" and dict(line.flags) == {
        "--envelope": "envelope", "--list-scenarios": "scenarios",
        "--list-parameters": "parameters"}
    help_text = line.parser().format_help()
    for name in NAMES:
        assert re.search(rf"^    {name}\b", help_text, re.M), help_text
    assert "--monte-carlo N" in help_text and "--envelope" in help_text


def test_campaign_seeds_and_the_old_monte_carlo_are_one_option():
    line = command_line()
    for spelling in ("--seeds", "--monte-carlo"):
        inv = line.parse(["campaign", spelling, "4", "--t-end", "2"])
        assert inv.command.name == "campaign" and inv.args.monte_carlo == 4
    flag = line.parse(["--monte-carlo", "4", "--t-end", "2"])   # the flag form: run with a count
    assert flag.command.name == "run" and flag.args.monte_carlo == 4
    with pytest.raises(UsageError, match="required: --seeds"):
        line.parse(["campaign", "--t-end", "2"])


# -- through cosim/run.py and hsvl1-cosim -----------------------------------------------------

def test_help_lists_the_subcommands(run_cli):
    proc = run_cli("--help")
    assert proc.returncode == 0, proc.stderr
    assert "COMMAND" in proc.stdout
    for name in NAMES:
        assert re.search(rf"^    {name}\b", proc.stdout, re.M), proc.stdout
    exe = Path(sys.executable).parent / "hsvl1-cosim"
    console = subprocess.run([str(exe), "--help"], capture_output=True, text=True, cwd=ROOT)
    # the same help, under its own name (not cosim/run.py)
    assert console.returncode == 0, console.stderr
    assert console.stdout.startswith("usage: hsvl1-cosim ") and "cosim/run.py" not in console.stdout
    assert console.stdout.replace("hsvl1-cosim", "PROG") == proc.stdout.replace("cosim/run.py",
                                                                                 "PROG")


@pytest.mark.parametrize("args, line", [
    (["bogus"], "cosim/run.py: error: argument COMMAND: invalid choice: 'bogus' (choose from "
                "'run', 'campaign', 'envelope', 'report', 'scenarios', 'parameters', 'study')"),
    (["run", "--bogus"], "cosim/run.py run: error: unrecognized arguments: --bogus"),
    (["campaign", "--seeds", "0", "--out", "OUT"],
     "cosim/run.py campaign: error: --monte-carlo must be >= 1, got 0"),
    (["envelope", "--arity", "0", "--out", "OUT"],
     "cosim/run.py envelope: error: --arity must be >= 1, got 0"),
    (["report", "OUT", "b"], "cosim/run.py report: error: unrecognized arguments: b"),
])
def test_a_bad_command_line_is_one_line_exit_2(run_cli, tmp_path, args, line):
    out = str(tmp_path / "o")
    assert _one_line(run_cli(*[out if a == "OUT" else a for a in args])) == line
    assert not (tmp_path / "o").exists()


def test_hsvl1_cosim_takes_the_subcommands(tmp_path):
    exe = Path(sys.executable).parent / "hsvl1-cosim"
    proc = subprocess.run([str(exe), "bogus"], capture_output=True, text=True, cwd=ROOT)
    assert "invalid choice: 'bogus'" in _one_line(proc)


@pytest.mark.slow
def test_run_writes_what_the_flag_form_writes(run_cli, real_ssp, tmp_path):
    args = ["--ssp", str(real_ssp), "--scenarios", "I", "--controllers", "baseline", "--t-end",
            "0.5", "--no-plots", "--engine", "direct"]
    flag = run_cli(*args, "--out", str(tmp_path / "flag"))
    sub = run_cli("run", *args, "--out", str(tmp_path / "sub"))
    assert flag.returncode == sub.returncode == 0, (flag.stderr, sub.stderr)
    for name in ("metrics.csv", "metrics.md", "timeseries/I_baseline.csv"):
        assert (tmp_path / "sub" / name).read_bytes() == (tmp_path / "flag" / name).read_bytes()
    def last(proc: subprocess.CompletedProcess[str], out: str) -> str:
        # the last line without its wall time (" in 0.1 s"), which differs from run to run
        line = proc.stderr.splitlines()[-1].replace(str(tmp_path / out), "OUT")
        return re.sub(r" in \d+\.\d s;", " in T s;", line)

    assert last(sub, "sub") == last(flag, "flag").replace("cosim/run.py:", "cosim/run.py run:")
    assert last(sub, "sub") == "1 run(s) in T s; results in OUT"


@pytest.mark.slow
def test_campaign_equals_monte_carlo(run_cli, real_ssp, tmp_path):
    args = ["--ssp", str(real_ssp), "--scenarios", "VI", "--controllers", "augmented",
            "--seed", "5", "--t-end", "1", "--no-plots", "--engine", "direct", "--workers", "1"]
    flag = run_cli("--monte-carlo", "2", *args, "--out", str(tmp_path / "flag"))
    sub = run_cli("campaign", "--seeds", "2", *args, "--out", str(tmp_path / "sub"))
    assert flag.returncode == sub.returncode == 0, (flag.stderr, sub.stderr)
    runs = [read_runs_csv(tmp_path / d / "montecarlo" / "runs.csv") for d in ("flag", "sub")]
    volatile = {"wall_time_s"}
    assert [{k: v for k, v in r.items() if k not in volatile} for r in runs[0]] == \
           [{k: v for k, v in r.items() if k not in volatile} for r in runs[1]]
    assert len(runs[0]) == 2 and {r["seed"] for r in runs[0]} == {"5", "6"}


@pytest.mark.slow
def test_envelope_writes_what_the_flag_form_writes(run_cli, build_dir, tmp_path):
    args = ["--no-linear", "--no-maps", "--no-progress", "--scenarios", "I", "--controllers",
            "baseline", "--t-end", "2", "--delay-limit", "0.02", "--workers", "1",
            "--ssp", str(build_dir / "HypersonicL1Delay.ssp")]
    flag = run_cli("--envelope", *args, "--out", str(tmp_path / "flag"))
    sub = run_cli("envelope", *args, "--out", str(tmp_path / "sub"))
    assert flag.returncode == sub.returncode == 0, (flag.stderr, sub.stderr)
    name = Path("envelope") / "delay_margin.csv"
    assert (tmp_path / "sub" / name).read_bytes() == (tmp_path / "flag" / name).read_bytes()
    assert flag.stderr.splitlines()[-1].startswith("cosim/run.py --envelope: ")
    assert sub.stderr.splitlines()[-1].startswith("cosim/run.py envelope: ")


@pytest.mark.slow
def test_report_writes_what_the_design_report_module_writes(run_cli, tmp_path):
    sub = run_cli("report", str(tmp_path / "sub"))
    module = subprocess.run([sys.executable, "-m", "cosim.study.design_report",
                             str(tmp_path / "mod")], capture_output=True, text=True, cwd=ROOT,
                            timeout=300)
    assert sub.returncode == module.returncode == 0, (sub.stderr, module.stderr)
    assert sub.stdout.strip() == str(tmp_path / "sub" / "design.md")
    assert (tmp_path / "sub" / "design.md").read_bytes() == \
           (tmp_path / "mod" / "design.md").read_bytes()

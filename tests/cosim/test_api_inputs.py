"""The Python API refuses wrong types and values in the CLI's words (cosim/README.md, "Python API").

Every bad argument of :func:`cosim.study.api.plan` / :func:`cosim.study.api.run` raises a
``ValueError`` subclass (``ConfigError``, ``ScenarioError``) with one line naming the argument by
its command-line spelling; where the command line can express the same mistake, the CLI's message
(``cosim/run.py: error: ...``, exit 2) is the very same text.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.common.types import ConfigError
from cosim.study import api
from cosim.study.scenarios import ScenarioError

ROOT = Path(__file__).resolve().parents[2]
NAN, INF = float("nan"), float("inf")

# (id, function, keyword arguments, exception, words of the message, CLI arguments or None)
BAD = [
    # overrides: the values of --set
    ("override text", "plan", {"overrides": {"L1Pitch.k": "six"}}, ConfigError,
     ["--set L1Pitch.k=six", "not a number"], ["--set", "L1Pitch.k=six"]),
    ("override nan", "plan", {"overrides": {"L1Pitch.k": NAN}}, ConfigError,
     ["--set L1Pitch.k=nan", "not finite"], ["--set", "L1Pitch.k=nan"]),
    ("override inf", "plan", {"overrides": {"L1Pitch.k": INF}}, ConfigError,
     ["--set L1Pitch.k=inf", "not finite"], ["--set", "L1Pitch.k=inf"]),
    ("override out of range", "plan", {"overrides": {"L1Pitch.k": -1}}, ConfigError,
     ["--set L1Pitch.k=-1", "out of range", "> 0"], ["--set", "L1Pitch.k=-1"]),
    ("override bool for a Real", "plan", {"overrides": {"L1Pitch.A_m": True}}, ConfigError,
     ["--set L1Pitch.A_m=true", "not a Boolean"], ["--set", "L1Pitch.A_m=true"]),
    ("override float for an Integer", "plan",
     {"overrides": {"HypersonicVehicle.substeps": 1.5}}, ConfigError,
     ["--set HypersonicVehicle.substeps=1.5", "Integer expected"],
     ["--set", "HypersonicVehicle.substeps=1.5"]),
    ("override of a dropped component", "run",
     {"controller": "baseline", "overrides": {"L1Pitch.k": 5}}, ConfigError,
     ["--set L1Pitch.k=5", "L1Pitch is not part of the baseline configuration"],
     ["--controllers", "baseline", "--set", "L1Pitch.k=5"]),
    ("override of dropped components in every configuration", "plan",
     {"controllers": ["baseline"], "overrides": {"L1Velocity.omega_0": 10.0}}, ConfigError,
     ["--set L1Velocity.omega_0=10.0", "not part of the baseline configuration"], None),
    ("override unknown component", "plan", {"overrides": {"Nobody.x": 1}}, ConfigError,
     ["--set Nobody.x=1", "no component 'Nobody'"], ["--set", "Nobody.x=1"]),
    ("override target without a dot", "plan", {"overrides": {"L1Pitch": 1}}, ConfigError,
     ["--set L1Pitch=1", "not Component.variable"], ["--set", "L1Pitch=1"]),
    ("override complex", "plan", {"overrides": {"L1Pitch.k": 1 + 2j}}, ConfigError,
     ["--set L1Pitch.k=", "not a number", "complex"], None),
    ("override None", "plan", {"overrides": {"L1Pitch.k": None}}, ConfigError,
     ["--set L1Pitch.k=", "not a number", "NoneType"], None),
    ("override list", "plan", {"overrides": {"L1Pitch.k": [6.0]}}, ConfigError,
     ["--set L1Pitch.k=", "not a number", "list"], None),
    ("override target not a str", "plan", {"overrides": {1: 6.0}}, ConfigError,
     ["--set 1", "target must be a str"], None),
    ("overrides not a mapping", "plan", {"overrides": [("L1Pitch.k", 6.0)]}, ConfigError,
     ["--set", "must be a mapping", "list"], None),
    # the horizon
    ("t_end text", "plan", {"t_end": "abc"}, ConfigError,
     ["--t-end 'abc'", "must be a number", "str"], None),
    ("t_end numeric text", "plan", {"t_end": "20"}, ConfigError,
     ["--t-end '20'", "must be a number", "str"], None),
    ("t_end bool", "plan", {"t_end": True}, ConfigError, ["--t-end True", "bool"], None),
    ("t_end complex", "plan", {"t_end": 1 + 1j}, ConfigError, ["--t-end", "complex"], None),
    ("t_end list", "plan", {"t_end": [1.0]}, ConfigError, ["--t-end [1.0]", "list"], None),
    ("t_end nan", "plan", {"t_end": NAN}, ConfigError, ["--t-end nan", "(0, 10000]"],
     ["--t-end", "nan"]),
    ("t_end inf", "plan", {"t_end": INF}, ConfigError, ["--t-end inf", "(0, 10000]"],
     ["--t-end", "inf"]),
    ("t_end not a multiple", "plan", {"t_end": 0.015}, ConfigError,
     ["0.015", "not a multiple of the step"], ["--t-end", "0.015"]),
    # the wall-clock limit of a run
    ("run_timeout zero", "plan", {"run_timeout": 0}, ConfigError,
     ["--run-timeout", "finite number of seconds > 0", "0"], ["--run-timeout", "0"]),
    ("run_timeout negative", "run", {"run_timeout": -5.0}, ConfigError,
     ["--run-timeout", "finite number of seconds > 0", "-5.0"], ["--run-timeout", "-5.0"]),
    ("run_timeout nan", "plan", {"run_timeout": NAN}, ConfigError,
     ["--run-timeout", "finite number of seconds > 0", "nan"], ["--run-timeout", "nan"]),
    ("run_timeout text", "plan", {"run_timeout": "60"}, ConfigError,
     ["--run-timeout '60'", "must be a number", "str"], None),
    # the seed and the campaign size
    ("seed text", "plan", {"seed": "1"}, ConfigError, ["--seed '1'", "integer", "str"], None),
    ("seed bool", "plan", {"seed": True}, ConfigError, ["--seed True", "bool"], None),
    ("seed float", "plan", {"seed": 2.0}, ConfigError, ["--seed 2.0", "integer", "float"],
     None),
    ("seed nan", "plan", {"seed": NAN}, ConfigError, ["--seed nan", "integer"], None),
    ("seed list", "plan", {"seed": [1]}, ConfigError, ["--seed [1]", "list"], None),
    ("seed out of range", "plan", {"seed": -1}, ConfigError,
     ["--seed", "HypersonicVehicle.seed", "[0, 2147483647]"], ["--seed", "-1"]),
    ("monte_carlo zero", "plan", {"monte_carlo": 0}, ConfigError,
     ["--monte-carlo must be >= 1, got 0"], ["--monte-carlo", "0"]),
    ("monte_carlo text", "plan", {"monte_carlo": "3"}, ConfigError,
     ["--monte-carlo '3'", "integer"], None),
    ("monte_carlo bool", "plan", {"monte_carlo": True}, ConfigError,
     ["--monte-carlo True", "bool"], None),
    # names
    ("scenario None", "run", {"scenario": None}, ConfigError,
     ["--scenarios", "None is not a name"], None),
    ("scenario number", "run", {"scenario": 1}, ConfigError,
     ["--scenarios", "1 is not a name"], None),
    ("scenario list", "run", {"scenario": ["I", "V"]}, ConfigError,
     ["--scenarios", "['I', 'V'] is not a name"], None),
    ("scenario unknown", "run", {"scenario": "IX"}, ScenarioError,
     ["unknown scenario 'IX'"], ["--scenarios", "IX"]),
    ("scenarios of numbers", "plan", {"scenarios": [1, 2]}, ConfigError,
     ["--scenarios", "1 is not a name"], None),
    ("scenarios given twice", "plan", {"scenarios": ["I", "I"]}, ConfigError,
     ["--scenarios: I is given twice"], ["--scenarios", "I,I"]),
    ("controller number", "run", {"controller": 1}, ConfigError,
     ["--controllers", "1 is not a name"], None),
    ("controller None", "run", {"controller": None}, ConfigError,
     ["--controllers", "None is not a name"], None),
    ("controller unknown", "run", {"controller": "fancy"}, ScenarioError,
     ["unknown controller 'fancy'"], ["--controllers", "fancy"]),
    ("controllers empty", "plan", {"controllers": []}, ConfigError,
     ["--controllers is empty"], None),
    ("engine unknown", "plan", {"engine": "gpu"}, ConfigError,
     ["--engine 'gpu' is not one of fmi, direct"], ["--engine", "gpu"]),
    ("engine number", "plan", {"engine": 1}, ConfigError, ["--engine 1 is not one of"], None),
    ("scheme unknown", "plan", {"scheme": "newton"}, ConfigError,
     ["--scheme 'newton' is not one of gauss-seidel, jacobi"], ["--scheme", "newton"]),
    ("scheme None", "plan", {"scheme": None}, ConfigError, ["--scheme None"], None),
    ("ssp number", "plan", {"ssp": 1}, ConfigError, ["--ssp 1", "expected a path"], None),
]


def _call(function: str, kwargs: dict, ssp: Path) -> None:
    """``api.plan`` (scenario I, augmented) or ``api.run`` with ``kwargs`` on top."""
    if function == "run":
        api.run(**{"scenario": "I", "controller": "augmented", "t_end": 0.05, "ssp": ssp,
                   **kwargs})
    else:
        args = {"scenarios": ["I"], "controllers": ["augmented"], "t_end": 0.05, "ssp": ssp,
                **kwargs}
        api.plan(args.pop("scenarios"), args.pop("controllers"), **args)


def _message(function: str, kwargs: dict, exc: type, ssp: Path) -> str:
    with pytest.raises(ValueError) as info:
        _call(function, kwargs, ssp)
    assert type(info.value) is exc, f"{type(info.value).__name__}: {info.value}"
    return str(info.value)


@pytest.mark.parametrize("function, kwargs, exc, words",
                         [(f, k, e, w) for _i, f, k, e, w, _c in BAD],
                         ids=[i for i, *_ in BAD])
def test_bad_argument_is_refused_in_one_line(real_ssp: Path, function: str, kwargs: dict,
                                             exc: type, words: list[str]):
    msg = _message(function, kwargs, exc, real_ssp)
    assert "\n" not in msg and msg.strip() == msg
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"


CLI_CASES = [(f, k, e, c) for _i, f, k, e, _w, c in BAD if c is not None]


@pytest.mark.parametrize("function, kwargs, exc, cli", CLI_CASES,
                         ids=[i for i, *_r, c in BAD if c is not None])
def test_cli_says_the_same(real_ssp: Path, tmp_path: Path, function: str, kwargs: dict,
                           exc: type, cli: list[str]):
    msg = _message(function, kwargs, exc, real_ssp)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "cosim" / "run.py"), "--ssp", str(real_ssp), "--scenarios",
         "I", "--controllers", "augmented", "--t-end", "0.05", "--no-plots", "--out", str(out),
         *cli], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    last = [ln for ln in proc.stderr.splitlines() if ln.strip()][-1]
    assert last.startswith("cosim/run.py: error: "), last
    assert last.removeprefix("cosim/run.py: error: ") == msg
    assert not out.exists()


# -- what the API takes ------------------------------------------------------------------------

def _starts(ssp: Path, overrides: dict, controllers=("augmented",)) -> list[dict]:
    specs, _ = api.plan(["I"], list(controllers), t_end=0.05, ssp=ssp, overrides=overrides)
    return [dict(s.start_values) for s in specs]


def test_override_text_is_read_like_set(real_ssp: Path):
    """A str value is the text of ``--set C.v=TEXT`` (cosim.engine.schedule.parse_value)."""
    as_text = _starts(real_ssp, {"L1Pitch.k": "6", "L1Pitch.accumulator": "true",
                                 "L1Pitch.omega_f": " 12.5 "})
    as_values = _starts(real_ssp, {"L1Pitch.k": 6, "L1Pitch.accumulator": True,
                                   "L1Pitch.omega_f": 12.5})
    assert as_text == as_values
    assert as_text[0]["L1Pitch.accumulator"] is True


def test_numpy_scalars_are_python_values(real_ssp: Path):
    got = _starts(real_ssp, {"L1Pitch.k": np.float64(6.0), "HypersonicVehicle.substeps":
                             np.int64(2), "L1Pitch.accumulator": np.bool_(True)})[0]
    assert got["L1Pitch.k"] == 6.0 and type(got["L1Pitch.k"]) is float
    assert got["HypersonicVehicle.substeps"] == 2 and type(got["HypersonicVehicle.substeps"]) is int
    assert got["L1Pitch.accumulator"] is True


def test_names_and_defaults(real_ssp: Path):
    specs, options = api.plan("I", None, t_end=1, ssp=real_ssp)
    assert options["scenarios"] == ["I"] and options["t_end"] == 1.0
    assert options["controllers"] == ["baseline", "augmented", "augmented-sat",
                                      "augmented-robust"]  # like the CLI
    specs, _ = api.plan(["IV"], ["baseline"], t_end=0.05, seed=np.int64(3), ssp=real_ssp)
    assert [s.scenario for s in specs] == ["IV"] and specs[0].seed == 3


def test_override_applies_where_a_configuration_keeps_the_component(real_ssp: Path):
    """In a matrix, an override of the L1 units goes to the configurations that have them."""
    starts = _starts(real_ssp, {"L1Pitch.k": 5}, controllers=("baseline", "augmented"))
    assert [s.get("L1Pitch.k") for s in starts] == [5, 5]  # the baseline run ignores it


def test_cli_refuses_a_set_of_a_dropped_component(run_cli, real_ssp: Path, tmp_path: Path):
    proc = run_cli("--ssp", str(real_ssp), "--scenarios", "I", "--controllers", "baseline",
                   "--t-end", "0.05", "--no-plots", "--out", str(tmp_path / "o"),
                   "--set", "L1FlightPath.omega_f=3")
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == ("cosim/run.py: error: --set L1FlightPath.omega_f=3: "
                                   "L1FlightPath is not part of the baseline configuration "
                                   "(dropped), so the value would change nothing")
    assert not (tmp_path / "o").exists()


def test_run_timeout_reaches_every_spec_and_the_options():
    """``run_timeout`` is the API's ``--run-timeout``: on every planned run and in the options."""
    specs, options = api.plan(["I"], ["baseline", "augmented"], t_end=1.0, run_timeout=12)
    assert [s.run_timeout for s in specs] == [12.0, 12.0]
    assert options["run_timeout"] == 12.0
    specs, options = api.plan(["I"], ["baseline"], t_end=1.0)
    assert specs[0].run_timeout is None and "run_timeout" not in options

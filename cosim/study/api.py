"""The Python API of the master: plan and run scenarios from a script or a notebook.

In the style of FMPy's ``simulate_fmu``: one call, arrays back::

    from cosim.study.api import run

    sim = run("V", "augmented", t_end=20.0)                  # build/HypersonicL1.ssp, FMI engine
    sim.status, sim.time[-1], sim["V"][-1]                    # 'ok', 20.0, ...
    sim.metrics[("V", "Linf")]                                # eq. 28 of the paper
    sim = run("I", "baseline", t_end=5.0, ssp="build/HypersonicL1Delay.ssp",
              overrides={"Component.variable": 0.05}, engine="direct", scheme="jacobi")

The command line (:mod:`cosim.run`) plans its runs with :func:`plan` and differs only in running
many specs in parallel and writing files (:mod:`cosim.study.batches`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from cosim.cli import validation as check
from cosim.common.types import ENGINES, SCHEMES, ConfigError, RunResult, RunSpec, StartValue
from cosim.engine import direct, fmi
from cosim.engine.schedule import parse_value, resolve_start_values, split_target
from cosim.runner.execution import execute
from cosim.study.metrics import run_metrics
from cosim.study.scenarios import SCENARIO_FILE, ScenarioBook, is_random, load_scenarios
from cosim.study.signal_units import result_units
from cosim.system.ssp import SSPError, SystemDescription
from unitdecl.checkout import CheckoutNotFound, checkout_root

#: The system run when none is given: ``build/HypersonicL1.ssp`` of the working directory if it
#: exists, else of the checkout.
DEFAULT_SSP = Path("build") / "HypersonicL1.ssp"


def in_checkout(path: Path) -> Path:
    """``path`` if it exists (relative to the working directory), else relative to the checkout
    (:func:`unitdecl.checkout.checkout_root`); ``path`` itself outside a checkout."""
    if path.exists() or path.is_absolute():
        return path
    try:
        return checkout_root() / path
    except CheckoutNotFound:
        return path


def default_ssp() -> Path:
    """:data:`DEFAULT_SSP` relative to the working directory, else to the checkout."""
    return in_checkout(DEFAULT_SSP)


def resolve_ssp(ssp: str | os.PathLike[str] | None) -> Path:
    """The system file a run uses: ``ssp`` (default :data:`DEFAULT_SSP`), a relative path read
    like the default, against the working directory and, where nothing is there, the checkout (so
    ``ssp="build/HypersonicL1Delay.ssp"`` means the same from a notebook in another folder).

    Raises
    ------
    ConfigError
        ``ssp`` is not a path.
    SSPError
        Nothing is there (the message names every place looked at).
    """
    given = None if ssp is None else check.as_path(ssp, "--ssp")
    path = in_checkout(given if given is not None else DEFAULT_SSP)
    if path.exists():
        return path
    rel = given if given is not None else DEFAULT_SSP
    tried = [str(rel)] if rel.is_absolute() else [str(Path.cwd() / rel)]
    if str(path) not in tried:
        tried.append(str(path))
    hint = "" if given is not None else "; build it with `make fmus`"
    raise SSPError(f"{rel}: no such SSP file (looked at {' and '.join(tried)}{hint})")


@dataclass
class Simulation:
    """What :func:`run` returns.

    Attributes
    ----------
    status : str
        ``"ok"``, ``"unstable"`` (left the envelope; data up to then) or ``"error"``.
    message : str
        Why, when not ok.
    time : numpy.ndarray
        ``t_k = k h`` [s].
    signals : dict of str to numpy.ndarray
        Every logged output by column name (plain name, ``Component.name`` where ambiguous).
    metrics : dict of (str, str) to float
        ``{(variable, metric): value}``, eq. 28 of the paper (``("V", "Linf")``, ...).
    result : RunResult
        The engine's full result (start values applied, calculated parameters, FMU messages).
    units : dict of str to str
        The unit of ``time`` and of every signal, as the units declare it (angles in ``rad``,
        angular rates in ``rad/s``: the time series keep the units' SI angles, the metrics and
        figures convert to degrees; docs/running.md, "Units").
    verdict : str
        The loss-of-control verdict of the run (docs/judgment.md): ``holds``, or why not
        (``departure``, ``oscillation of q``, ...); ``""`` for a run that failed with an error.
    t_verdict : float or None
        When the verdict's condition began [s] (``None``: the run holds).
    """

    status: str
    message: str
    time: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    metrics: dict[tuple[str, str], float] = field(default_factory=dict)
    result: RunResult | None = field(default=None, repr=False)
    units: dict[str, str] = field(default_factory=dict)
    verdict: str = ""
    t_verdict: float | None = None

    def __repr__(self) -> str:
        """One line: name, status, horizon, samples and signal names (not the arrays)."""
        name = self.result.spec.name if self.result is not None else "run"
        t_end = f"{self.time[-1]:g} s" if len(self.time) else "no data"
        why = f" ({self.message.splitlines()[0]})" if self.message else ""
        at = f" at t = {self.t_unstable:g} s" if self.t_unstable is not None else ""
        names = list(self.signals)
        shown = ", ".join(names[:8]) + (f", ... ({len(names)} in all)" if len(names) > 8 else "")
        verdict = f", {self.verdict}" if self.verdict else ""
        return (f"<Simulation {name}: {self.status}{at}{verdict}{why}; t = 0 .. {t_end}, "
                f"{len(self.time)} samples; signals {shown}; {len(self.metrics)} metrics>")

    def _repr_html_(self) -> str:
        """A notebook's view: scenario, configuration, status and verdict, horizon, the metrics
        (eq. 28; V in ft/s, gamma in deg) and the signals with their units; no arrays."""
        from html import escape

        spec = self.result.spec if self.result is not None else None
        facts = [("run", self.name),
                 ("scenario", spec.scenario if spec else ""),
                 ("configuration", spec.controller if spec else ""),
                 ("status", self.status + (f" at t = {self.t_unstable:g} s"
                                           if self.t_unstable is not None else "")),
                 ("verdict", self.verdict + (f" (from t = {self.t_verdict:g} s)"
                                             if self.t_verdict is not None else "")),
                 ("horizon", f"0 .. {self.time[-1]:g} s, {len(self.time)} samples"
                  if len(self.time) else "no data")]
        if self.message:
            facts.append(("message", self.message.splitlines()[0]))
        rows = "".join(f"<tr><th style='text-align:left'>{escape(k)}</th><td>{escape(str(v))}"
                       f"</td></tr>" for k, v in facts)
        unit = {"V": "ft/s", "gamma": "deg"}
        metrics = "".join(f"<tr><td>{escape(v)}</td><td>{escape(m)}</td><td>{x:.6g}</td>"
                          f"<td>{unit.get(v, '')}{'·s^½' if m == 'L2' else ''}</td></tr>"
                          for (v, m), x in self.metrics.items() if v in unit)
        signals = ", ".join(f"{escape(n)} [{escape(self.units.get(n, '') or '-')}]"
                            for n in self.signals)
        return (f"<table>{rows}</table>"
                + (f"<table><tr><th>variable</th><th>metric</th><th>value</th><th>unit</th>"
                   f"</tr>{metrics}</table>" if metrics else "")
                + f"<p><b>signals</b>: {signals}</p>")

    @property
    def t_unstable(self) -> float | None:
        """When the run left the envelope [s] (``None``: it did not)."""
        return self.result.t_unstable if self.result is not None else None

    @property
    def name(self) -> str:
        """The run's name (``V_augmented``), as the batch's files are named."""
        return self.result.spec.name if self.result is not None else "run"

    def __getitem__(self, name: str) -> np.ndarray:
        """``sim["V"]``: one signal (``sim["time"]`` is the time)."""
        return self.time if name == "time" else self.signals[name]

    def as_structured(self) -> np.ndarray:
        """The results as one structured array with a ``time`` field (FMPy's result format)."""
        names = ["time", *self.signals]
        out = np.zeros(len(self.time), dtype=[(n, np.float64) for n in names])
        for n in names:
            out[n] = self[n]
        return out

    def to_pandas(self) -> Any:
        """The results as a :class:`pandas.DataFrame` indexed by ``time`` [s]; the units are in
        ``df.attrs["units"]``, the run's metadata in ``df.attrs["metadata"]``."""
        import pandas as pd  # lazy: only callers of to_pandas pay for pandas

        df = pd.DataFrame(dict(self.signals), index=pd.Index(self.time.copy(), name="time"))
        df.attrs["units"] = dict(self.units)
        df.attrs["metadata"] = self.metadata()
        return df

    def to_mat(self, path: str | os.PathLike[str]) -> Path:
        """Write the results to a MATLAB file (:func:`cosim.study.timeseries_formats.write_mat`:
        ``time`` and every signal as double vectors, ``units`` and ``metadata`` structs)."""
        from cosim.study import timeseries_formats

        return timeseries_formats.write_mat(Path(path), self.table(), self.units,
                                            self.metadata())

    def table(self) -> dict[str, np.ndarray]:
        """``{"time": ..., signal: ...}`` in column order."""
        return {"time": self.time, **self.signals}

    def metadata(self) -> dict[str, Any]:
        """The run's facts as plain values (the record of ``run_metadata.json``)."""
        if self.result is None:
            return {"status": self.status, "message": self.message}
        from cosim.study.results_io import run_record

        return run_record(self.result)

    def plot(self, *names: str, reference: bool = True, ax: Any = None) -> Any:
        """Plot signals against time (:func:`cosim.study.plots.plot_signals`; angles in deg).

        Parameters
        ----------
        *names : str
            Signals to draw (default ``V`` and ``gamma``); each with its ``<name>_ref`` when the
            run has one and ``reference`` is true.
        reference : bool
            Overlay the reference signals.
        ax : matplotlib Axes, optional
            Draw into it (all names on one axis); default: a new figure, one axis per name.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from cosim.study import plots

        return plots.plot_signals(self, names or ("V", "gamma"), reference=reference, ax=ax)


def plan(scenarios: str | Sequence[str] | None = None,
         controllers: str | Sequence[str] | None = None, *,
         t_end: float | None = None, seed: int | None = None,
         overrides: Mapping[str, StartValue | str] | None = None,
         ssp: str | Path | None = None, engine: str = "fmi", scheme: str = "gauss-seidel",
         monte_carlo: int | None = None, run_timeout: float | None = None,
         step: float | None = None,
         origins: Mapping[str, str] | None = None,
         experiment: str | os.PathLike[str] = SCENARIO_FILE
         ) -> tuple[list[RunSpec], dict[str, Any]]:
    """Run specs of the scenario x controller matrix, every value checked before anything runs.

    Arguments are Python values: a wrong type or value raises a ``ValueError`` subclass whose
    one-line message names the argument by its command-line option (``t_end`` as ``--t-end``, an
    override as ``--set C.v=X``) and is the command line's message where it has the same case
    (cosim/README.md, "Python API").

    Parameters
    ----------
    scenarios : str or sequence of str, optional
        Roman numerals of the experiment file (a ``str`` is one name; default: all).
    controllers : str or sequence of str, optional
        Controller configurations of the experiment file (default ``None``: all of them, as the
        command line runs).
    t_end : int or float, optional
        Horizon [s] (default: the experiment file's); not a ``bool`` or a ``str``.
    seed : int, optional
        Random seed (default: the experiment file's); an integer, not a ``bool``, ``float`` or
        ``str``.
    overrides : mapping, optional
        ``{"Component.variable": value}`` start values applied after the scenario's; a value is a
        ``bool``, an integer or a real number, or a ``str`` read as the text of ``--set C.v=TEXT``
        (:func:`cosim.engine.schedule.parse_value`). An override of a component that every selected
        configuration drops is refused.
    ssp : str or Path, optional
        The system (default :data:`DEFAULT_SSP`); relative paths as :func:`resolve_ssp` reads
        them (the working directory, else the checkout).
    engine, scheme : str
        ``"fmi"`` | ``"direct"``; ``"gauss-seidel"`` | ``"jacobi"``.
    monte_carlo : int, optional
        Keep only the scenarios with a seeded process (all given ones must have one); >= 1.
    run_timeout : int or float, optional
        Wall-clock limit of each run [s] (``--run-timeout``; default: derived from the horizon,
        :func:`cosim.runner.isolation.run_time_limit`); finite and > 0.
    step : int or float, optional
        Communication step [s] (``--step``; default: the experiment file's, 0.01 s). A sampled
        unit takes every ``T_s / n`` (``hsvl1.sampling``); the direct engine only the default.
    origins : mapping, optional
        How messages name each override (the CLI passes ``"--set C.v=x"``).
    experiment : path-like, optional
        The experiment file whose scenarios, controller configurations, defaults, envelope and
        random switches are planned (default: the packaged ``cosim/study/scenarios.toml``,
        :data:`cosim.study.scenarios.SCENARIO_FILE`).

    Returns
    -------
    specs, options
        The specs, and the batch's options (recorded in ``run_metadata.json``).

    Raises
    ------
    ConfigError, SSPError, ScenarioError
        With a one-line message naming what was wrong.
    """
    book = load_scenarios(experiment)
    engine = check.as_choice(engine, ENGINES, "--engine")
    scheme = check.as_choice(scheme, SCHEMES, "--scheme")
    scen = [s.upper() for s in check.as_names(scenarios, "--scenarios") or book.scenarios]
    check.check_unique(scen, "--scenarios")
    for s in scen:
        book.scenario(s)
    ctrls = [c.lower() for c in check.as_names(controllers, "--controllers") or book.controllers]
    check.check_unique(ctrls, "--controllers")
    for c in ctrls:
        book.controller(c)
    t_end = book.t_end if t_end is None else check.as_real(t_end, "--t-end", "the horizon")
    step = book.step if step is None else check.as_real(step, "--step", "the communication step")
    check.check_t_end(t_end, step)
    check.check_step(step, book.step, t_end, engine)
    if seed is not None:
        seed = check.as_integer(seed, "--seed", "the seed")
    run_seed = book.seed if seed is None else seed
    if monte_carlo is not None:
        monte_carlo = check.as_integer(monte_carlo, "--monte-carlo", "the number of seeds")
        check.check_count(monte_carlo, "--monte-carlo", check.MAX_MONTE_CARLO)
    if run_timeout is not None:
        run_timeout = check.as_real(run_timeout, "--run-timeout", "the time limit of a run")
        if not (math.isfinite(run_timeout) and run_timeout > 0):
            raise ConfigError("--run-timeout must be a finite number of seconds > 0, "
                              f"got {run_timeout!r}")
    overrides, named = check.as_start_values(overrides, parse_value)
    origins = {**named, **(origins or {})}
    path = resolve_ssp(ssp)
    full, infos = (direct if engine == "direct" else fmi).describe(str(path))
    check.check_system(full, unit_ports(full, engine))
    seeded = [n for n, i in infos.items() if i.parameters.get("seed") == "integer"]
    _check_no_seed_override(full, overrides, origins, seed, run_seed)
    if seeded:
        check.check_seed(run_seed, infos, monte_carlo or 1)
    if monte_carlo is not None:
        scen = _random_scenarios(book, scen, overrides, given=bool(scenarios))
    check.check_not_dropped(full, overrides, origins,
                            [(c, book.controller(c).drop) for c in ctrls])
    specs = []
    for s in scen:
        for c in ctrls:
            cfg = book.controller(c)
            # scenario, then the configuration's start values, then the overrides
            starts = {**book.scenario(s).start_values, **cfg.start_values, **overrides}
            check.check_start_values(
                full, infos, starts,
                {t: origins.get(t, f"scenario {s}: {t}" if t in book.scenario(s).start_values
                                else f"controller {c}: {t}") for t in starts},
                [(c, cfg.drop)])
            resolve_start_values(full, infos, starts, run_seed)  # raises for unknown targets
            spec = RunSpec(ssp=str(path), scenario=s, controller=c, drop=cfg.drop,
                           start_values=starts, seed=run_seed, t_end=t_end, step=step,
                           scheme=scheme, engine=engine, envelope=book.envelope,
                           run_timeout=run_timeout)
            spec.n_steps()
            specs.append(spec)
    options = {"ssp": str(path), "engine": engine, "scheme": scheme, "seed": run_seed,
               "t_end": t_end, "step": step, "overrides": overrides,
               "scenarios": scen, "controllers": ctrls,
               "scenario_names": {s: book.scenario(s).name for s in scen}}
    if run_timeout is not None:  # recorded only when given: the default follows the horizon
        options["run_timeout"] = run_timeout
    return specs, options


def _check_no_seed_override(full: SystemDescription, overrides: Mapping[str, StartValue],
                            origins: Mapping[str, str], seed: int | None, run_seed: int) -> None:
    """Refuse an override of a component's ``seed``: the run's seed is recorded as ``--seed``,
    a per-component seed would be misreported."""
    for target in overrides:
        comp, var = split_target(target)
        if var == "seed" and full.has_component(comp):
            given = f"--seed {seed}" if seed is not None else f"--seed (default {run_seed})"
            raise ConfigError(f"{origins[target]} conflicts with {given}; give the seed with "
                              "--seed only (it goes to every component with a seed)")


def _random_scenarios(book: ScenarioBook, scen: list[str], overrides: Mapping[str, StartValue],
                      given: bool) -> list[str]:
    """The scenarios of ``scen`` with a seeded process (``--monte-carlo``); all of them when the
    scenarios were ``given``, at least one."""
    random = [s for s in scen if is_random({**book.scenario(s).start_values, **overrides},
                                           book.random_switches)]
    if given and random != scen:
        fixed = ", ".join(s for s in scen if s not in random)
        raise ConfigError(f"--monte-carlo: scenario(s) {fixed} have no random process")
    if not random:
        raise ConfigError("--monte-carlo: no random scenario selected")
    return random


def unit_ports(system: SystemDescription, engine: str) -> dict[str, dict[str, check.Port]]:
    """Every component's variables as connections see them: from its FMU's model description
    (``"fmi"``; already extracted by ``describe``) or its core block's declarations
    (``"direct"``)."""
    if engine == "direct":
        return {c.name: check.block_ports(direct.block_class(c.model_name))
                for c in system.components}
    return {c.name: check.fmu_ports(fmi.extract_fmu(c.path)[1]) for c in system.components}


def simulation(result: RunResult) -> Simulation:
    """A :class:`Simulation` of an engine's result (metrics computed here)."""
    rows = run_metrics(result)
    metrics = {(r.variable, r.metric): float(r.value) for r in rows}
    signals = {n: result.data[:, i].copy() for i, n in enumerate(result.names)}
    verdict, t_verdict = (rows[0].verdict, rows[0].t_verdict) if rows else ("", None)
    return Simulation(result.status, result.message, result.time.copy(), signals, metrics,
                      result, result_units(result), verdict, t_verdict)


def run(scenario: str = "I", controller: str = "augmented", *, t_end: float | None = None,
        seed: int | None = None, overrides: Mapping[str, StartValue] | None = None,
        ssp: str | Path | None = None, engine: str = "fmi",
        scheme: str = "gauss-seidel", run_timeout: float | None = None,
        experiment: str | os.PathLike[str] = SCENARIO_FILE,
        step: float | None = None) -> Simulation:
    """Run one scenario with one controller configuration and return its arrays and metrics.

    The run is checked like the command line's (:func:`plan`) and executed in a child process
    (:func:`cosim.runner.isolation.run_isolated`), so a unit that crashes cannot take the caller
    down. See the module docstring for an example; parameters as in :func:`plan` (``scenario`` and
    ``controller`` are one name each).

    Raises
    ------
    ConfigError, SSPError, ScenarioError
        For a run that cannot be set up (nothing is simulated). A run that fails once started
        returns with ``status == "error"`` and the reason in ``message``.
    """
    specs, _ = plan([scenario], [controller], t_end=t_end, seed=seed, overrides=overrides,
                    ssp=ssp, engine=engine, scheme=scheme, run_timeout=run_timeout,
                    experiment=experiment, step=step)
    return simulation(execute(specs, progress=False)[0])


def run_many(runs: Sequence[tuple[str, str]], *, workers: int | None = None,
             t_end: float | None = None, seed: int | None = None,
             overrides: Mapping[str, StartValue] | None = None, ssp: str | Path | None = None,
             engine: str = "fmi", scheme: str = "gauss-seidel",
             run_timeout: float | None = None,
             experiment: str | os.PathLike[str] = SCENARIO_FILE,
             step: float | None = None) -> list[Simulation]:
    """Run several ``(scenario, controller)`` pairs at once and return their simulations in the
    order asked.

    Every pair is checked first, as :func:`run` checks one (nothing is simulated if one is
    bad); the runs then go to ``workers`` forked children of this process at a time (default:
    the number of cores), so it works from a plain script without a ``__main__`` guard and from
    a notebook; a run that fails returns with ``status == "error"`` and does not stop the
    others. The other parameters are :func:`run`'s, the same for every pair.

    Raises
    ------
    ConfigError, SSPError, ScenarioError
        For a pair that cannot be set up (nothing is simulated).
    """
    specs: list[RunSpec] = []
    for i, pair in enumerate(runs):
        if not (isinstance(pair, tuple | list) and len(pair) == 2
                and all(isinstance(x, str) for x in pair)):
            raise ConfigError(f"run_many: item {i} must be a (scenario, controller) pair of "
                              f"names, got {pair!r}")
        (spec,), _ = plan([pair[0]], [pair[1]], t_end=t_end, seed=seed, overrides=overrides,
                          ssp=ssp, engine=engine, scheme=scheme, run_timeout=run_timeout,
                          experiment=experiment, step=step)
        specs.append(replace(spec, label=f"{spec.name}_{i}") if any(
            s.name == spec.name for s in specs) else spec)
    check.check_count(workers, "workers", check.MAX_WORKERS)
    return [simulation(r) for r in execute(specs, workers=workers, progress=False)]


def compare(sims: Sequence[Simulation], name: str = "V", *, reference: bool = True,
            ax: Any = None) -> Any:
    """One signal of several simulations on one axis, each labelled with its run's name, with
    the first one's reference (:func:`cosim.study.plots.plot_comparison`; angles in deg).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from cosim.study import plots

    return plots.plot_comparison(sims, name, reference=reference, ax=ax)

"""``[study]`` of ``scenarios.toml``: the grid of candidates, the stages' settings, the targets."""

from __future__ import annotations

import itertools
import tomllib
from dataclasses import dataclass
from pathlib import Path

from cosim.common.types import ConfigError
from cosim.study.scenarios import SCENARIO_FILE, load_scenarios

#: The reference rows every study evaluates beside the grid: the baseline and the paper's design.
BASELINE = "baseline"
PAPER = "augmented"


@dataclass(frozen=True)
class Targets:
    """``[study.targets]`` (issue #22): margins at each loop break (MIL-F-9490D), the simulated
    delay margin, the share of the paper's improvement kept in every cell of Tables 4-5."""

    gain_margin_dB: float
    phase_margin_deg: float
    delay_margin_s: float
    improvement_kept: float


@dataclass(frozen=True)
class Candidate:
    """One design: a configuration of ``scenarios.toml`` and start values on top of it.

    Attributes
    ----------
    name : str
        ``c<index>-<variant>`` for a grid point, or the reference's configuration name.
    variant : str
        The configuration the values are applied on (``baseline``, ``augmented``, ...).
    values : tuple of (str, float)
        ``(Component.variable, value)`` start values, in the order of the axes.
    """

    name: str
    variant: str
    values: tuple[tuple[str, float], ...]

    @property
    def overrides(self) -> dict[str, float]:
        """The start values as a mapping."""
        return dict(self.values)

    @property
    def point(self) -> str:
        """The grid point without the variant (linear margins do not depend on it)."""
        return ";".join(f"{k}={v:g}" for k, v in self.values)


@dataclass(frozen=True)
class StudyConfig:
    """``[study]`` (see the comment in ``scenarios.toml``)."""

    variants: tuple[str, ...]
    axes: tuple[tuple[str, tuple[float, ...]], ...]
    screen_pm_deg: float
    n_freq: int
    delay_limit_steps: int
    finalists: int
    vi_seeds: int
    vi_base_seed: int
    targets: Targets

    def candidates(self) -> list[Candidate]:
        """The grid: every combination of the axes' values under every variant."""
        names = [a for a, _ in self.axes]
        out = []
        for i, combo in enumerate(itertools.product(*(v for _, v in self.axes))):
            values = tuple(zip(names, (float(x) for x in combo), strict=True))
            out += [Candidate(f"c{i:03d}-{var}", var, values) for var in self.variants]
        return out


def references() -> list[Candidate]:
    """The baseline and the paper's design (no start values on top of their configuration)."""
    return [Candidate(BASELINE, BASELINE, ()), Candidate(PAPER, PAPER, ())]


def robust_configuration(path: str | Path = SCENARIO_FILE) -> str | None:
    """``[study] robust``: the configuration that carries the study's chosen design, if the file
    has both the key and that configuration (else None)."""
    with open(path, "rb") as fh:
        name = tomllib.load(fh).get("study", {}).get("robust")
    if not isinstance(name, str) or name not in load_scenarios(path).controllers:
        return None
    return name


def load_study(path: str | Path = SCENARIO_FILE) -> StudyConfig:
    """Read ``[study]``.

    Raises
    ------
    ConfigError
        The table is missing or malformed, or a variant is not a configuration of the file
        (one line naming the key).
    """
    with open(path, "rb") as fh:
        sec = tomllib.load(fh).get("study")
    name = Path(path).name
    if not isinstance(sec, dict):
        raise ConfigError(f"{name}: no [study] table")
    try:
        t = sec["targets"]
        cfg = StudyConfig(
            variants=tuple(str(v) for v in sec["variants"]),
            axes=tuple((str(k), tuple(float(x) for x in v)) for k, v in sec["axes"].items()),
            screen_pm_deg=float(sec["screen_pm_deg"]), n_freq=int(sec["n_freq"]),
            delay_limit_steps=int(sec["delay_limit_steps"]), finalists=int(sec["finalists"]),
            vi_seeds=int(sec["vi_seeds"]), vi_base_seed=int(sec["vi_base_seed"]),
            targets=Targets(float(t["gain_margin_dB"]), float(t["phase_margin_deg"]),
                            float(t["delay_margin_s"]), float(t["improvement_kept"])))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ConfigError(f"{name}: [study]: bad or missing {exc}") from None
    if not cfg.axes or any(not v for _, v in cfg.axes):
        raise ConfigError(f"{name}: [study.axes]: every axis needs values")
    if not cfg.variants:
        raise ConfigError(f"{name}: [study] variants: at least one configuration")
    if cfg.n_freq < 10 or cfg.delay_limit_steps < 1 or cfg.finalists < 1 or cfg.vi_seeds < 1:
        raise ConfigError(f"{name}: [study]: n_freq >= 10, delay_limit_steps, finalists and "
                          "vi_seeds >= 1 are required")
    known = load_scenarios(path).controllers
    for v in cfg.variants:
        if v not in known:
            raise ConfigError(f"{name}: [study] variants: unknown configuration {v!r} "
                              f"(one of {', '.join(known)})")
    return cfg

"""Figures of the paper's section 4 (matplotlib, Agg backend), written to ``OUT/figures/``.

- ``fig04_reference.png``: reference trajectories ``V_ref`` and ``gamma_ref`` (Figure 4).
- ``figNN_<scenario>_tracking.png``: ``V - V_ref`` [ft/s] and ``gamma - gamma_ref`` [deg],
  baseline above, augmented below (Figures 5, 7, ..., 15).
- ``figNN_<scenario>_controls.png``: ``Phi`` [-] and ``delta_e`` [deg], baseline above, augmented
  below (Figures 6, 8, ..., 16).

Configurations beyond the paper's two (``beyond_paper`` in ``scenarios.toml``, e.g. the
saturation-aware ``augmented-sat``, docs/design-log.md) get one more row each, below the paper's
two and
titled "beyond the paper".
"""

from __future__ import annotations

import atexit
import io
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from cosim.common.files import atomic_write
from cosim.common.types import RunResult
from cosim.study.scenarios import load_scenarios

SCENARIO_FIGURES = {"I": 5, "II": 7, "III": 9, "IV": 11, "V": 13, "VI": 15}
DEG = 180.0 / math.pi


def _usable(base_var: str, default: str) -> bool:
    """Whether matplotlib's default directory ``$base_var/matplotlib`` (else
    ``~/<default>/matplotlib``) exists or can be made, and is writable."""
    try:
        d = (Path(os.environ.get(base_var) or Path.home() / default) / "matplotlib").resolve()
        d.mkdir(parents=True, exist_ok=True)
    except (OSError, RuntimeError):  # RuntimeError: no home directory
        return False
    return d.is_dir() and os.access(d, os.W_OK)


def matplotlib_dirs() -> None:
    """Give matplotlib a private configuration directory when its default one is unusable.

    Call before matplotlib is imported (:func:`_pyplot`; the envelope command before importing
    python-control). With ``MPLCONFIGDIR`` unset and ``~/.config/matplotlib`` or
    ``~/.cache/matplotlib`` not writable (a read-only or missing ``HOME``), matplotlib makes a
    temporary directory itself and registers a plain ``shutil.rmtree`` of it with ``atexit``,
    which prints a traceback at exit when the batch's scratch root
    (:class:`cosim.common.scratch.ScratchRoot`) holding it is already gone. Here the directory is
    made in the same place, ``MPLCONFIGDIR`` names it (for the worker processes too) and its removal
    at exit ignores a directory that is gone already.
    """
    if os.environ.get("MPLCONFIGDIR") or "matplotlib" in sys.modules \
            or not sys.platform.startswith(("linux", "freebsd")):
        return
    if _usable("XDG_CONFIG_HOME", ".config") and _usable("XDG_CACHE_HOME", ".cache"):
        return
    try:
        d = tempfile.mkdtemp(prefix="matplotlib-")
    except OSError:  # matplotlib then says why, when a figure is drawn
        return
    atexit.register(shutil.rmtree, d, ignore_errors=True)
    os.environ["MPLCONFIGDIR"] = d


def _pyplot():
    matplotlib_dirs()
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    _pyplot().close(fig)
    return atomic_write(path, buf.getvalue())


def plot_reference(result: RunResult, out: str | os.PathLike[str]) -> Path:
    """Figure 4: the reference trajectories of one run."""
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    a1.plot(result.time, result.signal("V_ref"), color="C0")
    a1.set_ylabel("V_ref [ft/s]")
    a2.plot(result.time, result.signal("gamma_ref") * DEG, color="C1")
    a2.set_ylabel("gamma_ref [deg]")
    a2.set_xlabel("time [s]")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    fig.suptitle("Figure 4 - Reference trajectories")
    fig.tight_layout()
    return _save(fig, Path(out) / "figures" / "fig04_reference.png")


def _mark(ax, r: RunResult) -> None:
    if r.status == "unstable" and r.t_unstable is not None:
        ax.axvline(r.t_unstable, color="red", lw=0.8, ls="--")
        ax.text(r.t_unstable, ax.get_ylim()[1], f" unstable at t = {r.t_unstable:.2f} s",
                color="red", va="top", fontsize=8)


def _pair_figure(runs: Mapping[str, RunResult], scenario: str, name: str, kind: str,
                 out: Path) -> Path:
    plt = _pyplot()
    book = load_scenarios()
    known = list(book.controllers)
    ctrls = sorted(runs, key=lambda c: (known.index(c) if c in known else len(known), c))
    beyond = {c for c in ctrls if c in book.controllers and book.controllers[c].beyond_paper}
    colors = {"baseline": "C0", "augmented": "C2"}
    fig, axes = plt.subplots(len(ctrls), 2, figsize=(11, 3.2 * len(ctrls) + 0.6), squeeze=False,
                             sharex=True)
    for row, ctrl in enumerate(ctrls):
        r = runs[ctrl]
        if kind == "tracking":
            series = [(r.signal("V") - r.signal("V_ref"), "V - V_ref [ft/s]"),
                      ((r.signal("gamma") - r.signal("gamma_ref")) * DEG,
                       "gamma - gamma_ref [deg]")]
        else:
            series = [(r.signal("Phi"), "Phi [-]"), (r.signal("delta_e") * DEG, "delta_e [deg]")]
        for col, (y, label) in enumerate(series):
            ax = axes[row][col]
            ax.plot(r.time, y, lw=0.8, color=colors.get(ctrl, "C3"))
            ax.set_ylabel(label)
            ax.set_title(f"{ctrl} (beyond the paper)" if ctrl in beyond else f"{ctrl}",
                         fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.set_xlim(0.0, max(rr.spec.t_end for rr in runs.values()))
            _mark(ax, r)
        for col in range(2):
            axes[-1][col].set_xlabel("time [s]")
    num = SCENARIO_FIGURES.get(scenario)
    what = "Tracking errors" if kind == "tracking" else "Control inputs"
    fignum = f"Figure {num + (kind != 'tracking')} - " if num else ""
    extra = [c for c in ctrls if c in beyond]
    tail = (f"; then {', '.join(extra)} (beyond the paper)" if extra else "")
    fig.suptitle(f"{fignum}{what}: scenario {scenario} ({name}). Above: baseline, below: "
                 f"L1 augmented{tail}")
    fig.tight_layout()
    return _save(fig, out / "figures" / figure_name(scenario, kind))


def figure_name(scenario: str, kind: str) -> str:
    """File name of the ``kind`` (``tracking``/``controls``) figure of ``scenario``."""
    num = SCENARIO_FIGURES.get(scenario)
    stem = f"fig{num + (kind != 'tracking'):02d}_" if num else "fig_"
    return f"{stem}{scenario}_{kind}.png"


def expected_figures(scenarios: Sequence[str]) -> set[str]:
    """Names of the files :func:`plot_all` writes when ``scenarios`` have a usable run."""
    names = {figure_name(s, k) for s in scenarios for k in ("tracking", "controls")}
    return names | {"fig04_reference.png"} if names else set()


def plot_scenario(runs: Mapping[str, RunResult], scenario: str, name: str,
                  out: str | os.PathLike[str]) -> list[Path]:
    """Tracking-error and control-input figures of one scenario (``runs`` by controller)."""
    usable = {c: r for c, r in runs.items() if r.status in ("ok", "unstable") and r.data.size}
    if not usable:
        return []
    return [_pair_figure(usable, scenario, name, k, Path(out)) for k in ("tracking", "controls")]


class PlotsInterrupted(Exception):
    """:func:`plot_all` stopped because its ``stop`` callback said so."""


def plot_all(results: Sequence[RunResult], out: str | os.PathLike[str],
             names: Mapping[str, str] | None = None,
             stop: Callable[[], bool] | None = None) -> list[Path]:
    """Figure 4 (from the longest usable run) and the per-scenario figures.

    ``stop`` is asked before every figure; when it returns True, :class:`PlotsInterrupted` is
    raised (the figures written so far stay in ``out/figures``).
    """
    def check() -> None:
        if stop is not None and stop():
            raise PlotsInterrupted("figures interrupted")

    paths: list[Path] = []
    usable = [r for r in results if r.status in ("ok", "unstable") and r.data.size]
    if not usable:
        return paths
    longest = max(usable, key=lambda r: r.time[-1])
    check()
    paths.append(plot_reference(longest, out))
    by_scen: dict[str, dict[str, RunResult]] = {}
    for r in usable:
        by_scen.setdefault(r.spec.scenario, {})[r.spec.controller] = r
    for scen, runs in by_scen.items():
        check()
        paths += plot_scenario(runs, scen, (names or {}).get(scen, ""), out)
    return paths

"""Figures of the paper's section 4 (matplotlib, Agg backend), written to ``OUT/figures/``, each
as PNG (:data:`DPI`) and SVG, titles wrapped to fit the canvas (:func:`fit_texts`).

- ``fig04_reference.png``: reference trajectories ``V_ref`` and ``gamma_ref`` (Figure 4).
- ``figNN_<scenario>_tracking.png`` (Figures 5, 7, ..., 15): above, ``V`` and ``gamma`` of every
  configuration against their reference; below, the tracking errors ``V - V_ref`` [ft/s] and
  ``gamma - gamma_ref`` [deg] of every configuration overlaid on one scale, with a legend.
- ``figNN_<scenario>_controls.png`` (Figures 6, 8, ..., 16): ``Phi`` [-] and ``delta_e`` [deg],
  actual position against the command, one row per configuration, one scale per column, with the
  actuator limits (``Phi_max``, ``de_max``; after a fault the effective limit, limit times
  effectiveness: :mod:`cosim.study.figure_facts`).

Every time axis marks the faults of the run (engine at ``Phi_fault_time``, elevator at
``delta_e_fault_time``, scenarios V and VI) and, for a run that left the envelope, the time it
did. Angles, logged in rad (:mod:`cosim.study.signal_units`), are shown in degrees. The titles
name the configurations drawn (``--controllers``); configurations beyond the paper
(``beyond_paper`` in ``scenarios.toml``) are labelled so.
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


#: Resolution of the PNG files [dpi]; an SVG file is written beside each PNG.
DPI = 150
#: Symbols of the signals on the axes (matplotlib mathtext).
SYMBOLS = {"V": r"$V$", "V_ref": r"$V_{ref}$", "gamma": r"$\gamma$", "gamma_ref": r"$\gamma_{ref}$",
           "Phi": r"$\Phi$", "Phi_c": r"$\Phi_c$", "delta_e": r"$\delta_e$",
           "delta_e_c": r"$\delta_{e,c}$", "theta": r"$\theta$", "q": r"$q$", "h": r"$h$",
           "alpha": r"$\alpha$", "eta1": r"$\eta_1$", "eta2": r"$\eta_2$"}
#: Smallest half-height of an axis, by displayed unit: a short run whose error is round-off
#: noise is drawn on this scale instead of being blown up to fill the axis.
MIN_HALF_SPAN = {"ft/s": 0.5, "deg": 0.01, "-": 0.005, "ft": 1.0, "deg/s": 0.01}
#: Line colour of each configuration; none is a red, which marks the actuator limits and losses.
COLORS = {"baseline": "C0", "augmented": "C2", "augmented-sat": "C1", "augmented-robust": "C4"}


def symbol(name: str) -> str:
    """The mathtext symbol of a signal (its name where none is defined)."""
    return SYMBOLS.get(name, name)


def fit_texts(fig) -> None:
    """Wrap the figure's title and the axes' titles that would reach past the canvas, so that
    nothing is drawn outside it (``tests/cosim/test_figures.py`` checks every figure type)."""
    import textwrap

    renderer = fig.canvas.get_renderer()
    width = fig.bbox.width
    texts = [t for t in [getattr(fig, "_suptitle", None)] if t is not None]
    texts += [ax.title for ax in fig.axes]
    for t in texts:
        raw = " ".join(t.get_text().split())
        if not raw:
            continue
        chars = len(raw)
        for _ in range(8):
            bb = t.get_window_extent(renderer)
            if bb.x0 >= 0 and bb.x1 <= width:
                break
            chars = max(16, int(chars * min(0.95, 0.95 * width / max(bb.width, 1.0))))
            t.set_text("\n".join(textwrap.wrap(raw, chars)))
    engine = fig.get_layout_engine()
    if engine is not None and type(engine).__name__ == "TightLayoutEngine":
        fig.tight_layout()


#: Seed of the ids in the SVG files (matplotlib draws them at random otherwise).
SVG_SALT = "hsvl1"


def _save(fig, path: Path) -> Path:
    """Write ``path`` (PNG, :data:`DPI`) and the same figure as SVG beside it (byte for byte the
    same for the same figure); close the figure. Titles are wrapped to fit the canvas first
    (:func:`fit_texts`)."""
    fig.draw_without_rendering()  # the layout, for the extents fit_texts measures
    fit_texts(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    svg = io.BytesIO()
    import matplotlib

    # the same figure gives the same bytes: fixed ids (svg.hashsalt) and no date in the metadata
    with matplotlib.rc_context({"svg.hashsalt": SVG_SALT}):
        fig.savefig(svg, format="svg", metadata={"Date": None})
    _pyplot().close(fig)
    atomic_write(path.with_suffix(".svg"), svg.getvalue())
    return atomic_write(path, buf.getvalue())


def _display(r: RunResult, y, unit: str):
    """Values and unit to show: angles (declared ``rad``, ``rad/s``) in degrees."""
    if unit == "rad":
        return y * DEG, "deg"
    if unit == "rad/s":
        return y * DEG, "deg/s"
    return y, unit or "-"


def _unit(r: RunResult, name: str) -> str:
    from cosim.study.signal_units import result_units

    return result_units(r).get(name, "")


def _min_span(ax, unit: str) -> None:
    """Keep the axis at least :data:`MIN_HALF_SPAN` high around its data."""
    half = MIN_HALF_SPAN.get(unit)
    if half is None:
        return
    lo, hi = ax.get_ylim()
    if hi - lo < 2 * half:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - half, mid + half)


def plot_reference(result: RunResult, out: str | os.PathLike[str]) -> Path:
    """Figure 4: the reference trajectories of one run."""
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, layout="constrained")
    for ax, name, color in ((a1, "V_ref", "C0"), (a2, "gamma_ref", "C1")):
        y, unit = _display(result, result.signal(name), _unit(result, name))
        ax.plot(result.time, y, color=color)
        ax.set_ylabel(f"{symbol(name)} [{unit}]")
        ax.grid(True, alpha=0.3)
        _min_span(ax, unit)
    a2.set_xlabel("time [s]")
    a1.set_xlim(0.0, result.spec.t_end)
    fig.suptitle("Figure 4: reference trajectories of velocity and flight-path angle")
    return _save(fig, Path(out) / "figures" / "fig04_reference.png")


def _mark(ax, r: RunResult) -> None:
    if r.status == "unstable" and r.t_unstable is not None:
        ax.axvline(r.t_unstable, color="red", lw=0.8, ls="--")
        ax.text(r.t_unstable, 0.02, f"unstable at t = {r.t_unstable:.2f} s ",
                transform=ax.get_xaxis_transform(), color="red", va="bottom", ha="right",
                fontsize=8)


def _mark_faults(ax, facts, t_end: float, label: bool) -> None:
    """Dotted vertical lines at the faults of the run (engine, elevator) within the horizon."""
    for t, what in facts.faults:
        if t <= t_end:
            ax.axvline(t, color="0.35", lw=0.9, ls=":")
            if label:
                ax.text(t, 0.99, f"{what} ", transform=ax.get_xaxis_transform(), fontsize=7,
                        color="0.25", va="top", ha="right")


def _order(runs: Mapping[str, RunResult]) -> tuple[list[str], set[str]]:
    book = load_scenarios()
    known = list(book.controllers)
    ctrls = sorted(runs, key=lambda c: (known.index(c) if c in known else len(known), c))
    beyond = {c for c in ctrls if c in book.controllers and book.controllers[c].beyond_paper}
    return ctrls, beyond


def _label(ctrl: str, beyond: set[str]) -> str:
    return f"{ctrl} (beyond the paper)" if ctrl in beyond else ctrl


def _tracking_figure(runs: Mapping[str, RunResult], scenario: str, name: str, out: Path) -> Path:
    """Responses against their references (above) and the tracking errors of every configuration
    on one scale (below), with the faults marked."""
    from cosim.study.figure_facts import actuator_facts

    plt = _pyplot()
    ctrls, beyond = _order(runs)
    t_end = max(rr.spec.t_end for rr in runs.values())
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5), sharex=True, layout="constrained")
    first = runs[ctrls[0]]
    for col, var in enumerate(("V", "gamma")):
        unit = _unit(first, var)
        ref, shown = _display(first, first.signal(f"{var}_ref"), unit)
        top, bottom = axes[0][col], axes[1][col]
        top.plot(first.time, ref, color="k", lw=1.0, ls="--", label="reference")
        for ctrl in ctrls:
            r = runs[ctrl]
            y, _u = _display(r, r.signal(var), unit)
            e, _u = _display(r, r.signal(var) - r.signal(f"{var}_ref"), unit)
            color = COLORS.get(ctrl, f"C{4 + ctrls.index(ctrl)}")
            top.plot(r.time, y, lw=0.9, color=color, label=_label(ctrl, beyond))
            bottom.plot(r.time, e, lw=0.9, color=color, label=_label(ctrl, beyond))
            _mark(bottom, r)
        top.set_ylabel(f"{symbol(var)} [{shown}]")
        bottom.set_ylabel(f"{symbol(var)} $-$ {symbol(var + '_ref')} [{shown}]")
        bottom.set_xlabel("time [s]")
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
            ax.set_xlim(0.0, t_end)
            _min_span(ax, shown)
            _mark_faults(ax, actuator_facts(first.spec), t_end, label=ax is top)
    axes[0][0].legend(fontsize=8, loc="best")
    axes[1][0].legend(fontsize=8, loc="best")
    num = SCENARIO_FIGURES.get(scenario)
    fignum = f"Figure {num}: " if num else ""
    fig.suptitle(f"{fignum}scenario {scenario} ({name}), tracking of {', '.join(ctrls)}: "
                 "response against reference (above), tracking error on one scale (below)")
    return _save(fig, out / "figures" / figure_name(scenario, "tracking"))


def _controls_figure(runs: Mapping[str, RunResult], scenario: str, name: str, out: Path) -> Path:
    """Command (dashed) against actual position (solid) of the throttle and the elevator, one row
    per configuration on one scale per column, with the actuator limits (before and after the
    faults) and the faults marked."""
    from cosim.study.figure_facts import actuator_facts

    plt = _pyplot()
    ctrls, beyond = _order(runs)
    t_end = max(rr.spec.t_end for rr in runs.values())
    fig, axes = plt.subplots(len(ctrls), 2, figsize=(12, 2.9 * len(ctrls) + 1.0), squeeze=False,
                             sharex=True, sharey="col", layout="constrained")
    for row, ctrl in enumerate(ctrls):
        r = runs[ctrl]
        facts = actuator_facts(r.spec)
        color = COLORS.get(ctrl, f"C{4 + row}")
        for col, (var, cmd) in enumerate((("Phi", "Phi_c"), ("delta_e", "delta_e_c"))):
            ax = axes[row][col]
            unit = _unit(r, var)
            y, shown = _display(r, r.signal(var), unit)
            ax.plot(r.time, y, lw=0.9, color=color, label=f"actual {symbol(var)}")
            if r.has(cmd):
                c, _u = _display(r, r.signal(cmd), unit)
                ax.plot(r.time, c, lw=0.7, color="k", ls="--", alpha=0.7,
                        label=f"command {symbol(cmd)}")
            t_lim, hi, lo = facts.limit_steps(var, t_end, degrees=shown == "deg")
            ax.step(t_lim, hi, where="post", color="firebrick", lw=0.9, label="actuator limit")
            if lo is not None:
                ax.step(t_lim, lo, where="post", color="firebrick", lw=0.9)
            band = hi.max() - (lo.min() if lo is not None else 0.0)
            ax.set_ylim((lo.min() if lo is not None else 0.0) - 0.2 * band, hi.max() + 0.2 * band)
            ax.set_ylabel(f"{symbol(var)} [{shown}]")
            ax.set_title(_label(ctrl, beyond), fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.set_xlim(0.0, t_end)
            _mark_faults(ax, facts, t_end, label=row == 0)
            _mark(ax, r)
            if row == 0:
                ax.legend(fontsize=7, loc="lower left")
    for col in range(2):
        axes[-1][col].set_xlabel("time [s]")
    num = SCENARIO_FIGURES.get(scenario)
    fignum = f"Figure {num + 1}: " if num else ""
    fig.suptitle(f"{fignum}scenario {scenario} ({name}), control inputs of {', '.join(ctrls)}: "
                 "command against actual position, with the actuator limits")
    return _save(fig, out / "figures" / figure_name(scenario, "controls"))


def _pair_figure(runs: Mapping[str, RunResult], scenario: str, name: str, kind: str,
                 out: Path) -> Path:
    if kind == "tracking":
        return _tracking_figure(runs, scenario, name, out)
    return _controls_figure(runs, scenario, name, out)


def plot_signals(sim, names: Sequence[str], reference: bool = True, ax=None):
    """Signals of a :class:`cosim.study.api.Simulation` against time, angles in degrees, each with
    its reference ``<name>_ref`` when present (``Simulation.plot``); returns the figure."""
    plt = _pyplot()
    if ax is None:
        fig, axes = plt.subplots(len(names), 1, figsize=(9, 2.6 * len(names) + 0.6),
                                 sharex=True, squeeze=False, layout="constrained")
        axs = [a[0] for a in axes]
    else:
        fig, axs = ax.figure, [ax] * len(names)
    for a, n in zip(axs, names, strict=True):
        if n not in sim.signals:
            raise KeyError(f"{n!r} is not a signal of this run (it has {', '.join(sim.signals)})")
        unit = sim.units.get(n, "")
        y, shown = _display(sim.result, sim[n], unit)
        a.plot(sim.time, y, label=symbol(n))
        if reference and f"{n}_ref" in sim.signals:
            a.plot(sim.time, _display(sim.result, sim[f"{n}_ref"], unit)[0], "k--", lw=0.9,
                   label=symbol(f"{n}_ref"))
        a.set_ylabel(f"{symbol(n)} [{shown}]" if ax is None else f"[{shown}]")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    axs[-1].set_xlabel("time [s]")
    return fig


def plot_comparison(sims, name: str, reference: bool = True, ax=None):
    """One signal of several :class:`cosim.study.api.Simulation` on one axis (angles in deg),
    each labelled with its run's name and drawn in its configuration's colour where it has one
    (:data:`COLORS`), with the first one's ``<name>_ref`` when present (``cosim.api.compare``);
    returns the figure."""
    if not sims:
        raise ValueError("compare: no simulations given")
    plt = _pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=(9, 3.4), layout="constrained")
    else:
        fig = ax.figure
    shown = "-"
    for i, sim in enumerate(sims):
        if name not in sim.signals:
            raise KeyError(f"{name!r} is not a signal of {sim.name} (it has "
                           f"{', '.join(sim.signals)})")
        y, shown = _display(sim.result, sim[name], sim.units.get(name, ""))
        ctrl = sim.result.spec.controller if sim.result is not None else ""
        ax.plot(sim.time, y, lw=0.9, color=COLORS.get(ctrl, f"C{5 + i}"), label=sim.name)
    first = sims[0]
    if reference and f"{name}_ref" in first.signals:
        ref, _u = _display(first.result, first[f"{name}_ref"], first.units.get(name, ""))
        ax.plot(first.time, ref, "k--", lw=0.9, label=symbol(f"{name}_ref"))
    ax.set_ylabel(f"{symbol(name)} [{shown}]")
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def figure_name(scenario: str, kind: str) -> str:
    """File name of the ``kind`` (``tracking``/``controls``) figure of ``scenario``."""
    num = SCENARIO_FIGURES.get(scenario)
    stem = f"fig{num + (kind != 'tracking'):02d}_" if num else "fig_"
    return f"{stem}{scenario}_{kind}.png"


def expected_figures(scenarios: Sequence[str]) -> set[str]:
    """Names of the files :func:`plot_all` writes when ``scenarios`` have a usable run (each
    figure as PNG and SVG)."""
    names = {figure_name(s, k) for s in scenarios for k in ("tracking", "controls")}
    names = names | {"fig04_reference.png"} if names else set()
    return names | {n.removesuffix(".png") + ".svg" for n in names}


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

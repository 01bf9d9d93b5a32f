"""Every figure type is drawn inside its canvas, says what it shows and marks what the issue #21
asked for: the paper's figures (reference, tracking, controls), a Simulation's plot and the
fault-severity maps; each written as PNG (150 dpi) and SVG."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.common.types import RunResult, RunSpec
from cosim.study import plots
from cosim.study.envelope import severity
from cosim.study.figure_facts import actuator_facts

NAMES = ("V", "V_ref", "gamma", "gamma_ref", "q", "Phi", "delta_e", "Phi_c", "delta_e_c")


def _run(ssp: Path, scenario: str, ctrl: str, t_end: float, starts=None,
         status: str = "ok") -> RunResult:
    spec = RunSpec(str(ssp), scenario, ctrl, t_end=t_end, engine="direct",
                   start_values=starts or {})
    t = np.arange(int(round(t_end / 0.01)) + 1) * 0.01
    rng = np.random.default_rng(len(ctrl))
    cols = {"V": 7700 + 0.1 * np.sin(t / 9), "V_ref": np.full_like(t, 7700.0),
            "gamma": 1e-3 * np.sin(t / 20) + 1e-15 * rng.standard_normal(len(t)),
            "gamma_ref": 1e-3 * np.sin(t / 20), "q": np.zeros_like(t),
            "Phi": 0.3 + 0.1 * np.sin(t / 30), "delta_e": 0.2 + 0.01 * np.sin(t / 7),
            "Phi_c": 0.31 + 0.1 * np.sin(t / 30), "delta_e_c": 0.21 + 0.01 * np.sin(t / 7)}
    data = np.column_stack([cols[n] for n in NAMES])
    return RunResult(spec, status, t_unstable=t_end if status == "unstable" else None,
                     time=t, names=NAMES, data=data)


def _outside(fig) -> list[str]:
    """What is drawn outside the canvas (a pixel of slack): each axes with everything it draws
    (ticks in view, labels, title, legend, texts: ``Axes.get_tightbbox``), the figure's title
    and its other texts."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not hasattr(fig.canvas, "get_renderer"):  # closed by _save: draw it on Agg again
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    w, h = fig.bbox.width, fig.bbox.height
    parts = [(f"axes {ax.get_title()!r}", ax.get_tightbbox(renderer)) for ax in fig.axes]
    texts = [t for t in [getattr(fig, "_suptitle", None), *fig.texts] if t is not None]
    parts += [(repr(t.get_text()), t.get_window_extent(renderer)) for t in texts
              if t.get_visible() and t.get_text().strip()]
    return [f"{what} at {bb}" for what, bb in parts if bb is not None
            and (bb.x0 < -1 or bb.y0 < -1 or bb.x1 > w + 1 or bb.y1 > h + 1)]


@pytest.fixture
def captured(monkeypatch):
    """The figures as they are saved (after the titles were fitted), and the files written."""
    figs: dict[str, object] = {}
    real = plots._save

    def keep(fig, path):
        out = real(fig, path)
        figs[path.name] = fig
        return out

    monkeypatch.setattr(plots, "_save", keep)
    return figs


def test_scenario_figures_fit_their_canvas_and_name_what_they_show(tmp_path, captured,
                                                                    real_ssp):
    fault = {"HypersonicVehicle.reduced_control": True}
    runs = [_run(real_ssp, "V", "baseline", 250.0, fault, status="unstable"),
            _run(real_ssp, "V", "augmented-sat", 250.0, fault)]
    paths = plots.plot_all(runs, tmp_path, {"V": "reduced control functionality"})
    names = {p.name for p in (tmp_path / "figures").iterdir()}
    assert names == plots.expected_figures(["V"]) and len(paths) == 3
    assert all(n.endswith((".png", ".svg")) for n in names)
    from PIL import Image

    with Image.open(tmp_path / "figures" / "fig13_V_tracking.png") as im:
        assert round(im.info["dpi"][0]) >= 150
    for name, fig in captured.items():
        assert _outside(fig) == [], name
    track = captured["fig13_V_tracking.png"]
    title = track._suptitle.get_text().replace("\n", " ")
    assert title.startswith("Figure 13: scenario V") and "baseline, augmented-sat" in title
    assert "Above: baseline" not in title and "below: L1 augmented" not in title
    # errors of both configurations overlaid on one axis, with a legend
    err_ax = track.axes[2]
    assert [ln.get_label() for ln in err_ax.get_lines() if not ln.get_label().startswith("_")] \
        == ["baseline", "augmented-sat (beyond the paper)"]
    assert err_ax.get_legend() is not None
    # the response against its reference
    assert "reference" in [ln.get_label() for ln in track.axes[0].get_lines()]
    assert track.axes[3].get_ylabel() == r"$\gamma$ $-$ $\gamma_{ref}$ [deg]"
    # the faults marked at 120 s and 200 s
    xs = {round(float(ln.get_xdata()[0]), 6) for ln in track.axes[0].get_lines()
          if len(ln.get_xdata()) == 2 and ln.get_xdata()[0] == ln.get_xdata()[1]}
    assert {120.0, 200.0} <= xs
    controls = captured["fig14_V_controls.png"]
    labels = [ln.get_label() for ln in controls.axes[0].get_lines()
              if not ln.get_label().startswith("_")]
    assert labels[:3] == [r"actual $\Phi$", r"command $\Phi_c$", "actuator limit"]
    assert controls.axes[1].get_ylabel() == r"$\delta_e$ [deg]"
    # the two rows on one scale per column
    assert controls.axes[0].get_ylim() == controls.axes[2].get_ylim()


def test_limit_lines_follow_the_faults():
    spec = RunSpec("x.ssp", "V", "baseline", t_end=300.0,
                   start_values={"HypersonicVehicle.reduced_control": True})
    facts = actuator_facts(spec)
    assert facts.faults == ((120.0, "engine fault"), (200.0, "elevator fault"))
    t, hi, lo = facts.limit_steps("Phi", 300.0)
    assert list(t) == [0.0, 120.0, 300.0] and hi[0] == pytest.approx(1.2)
    assert hi[1] == pytest.approx(1.2 * facts.Phi_effectiveness) and lo is None
    t, hi, lo = facts.limit_steps("delta_e", 300.0, degrees=True)
    assert hi[0] == pytest.approx(30.0, abs=1e-3) and lo[0] == pytest.approx(-30.0, abs=1e-3)
    assert hi[1] == pytest.approx(30.0 * facts.delta_e_effectiveness, abs=1e-3)
    nominal = actuator_facts(RunSpec("x.ssp", "I", "baseline", t_end=300.0))
    assert nominal.faults == () and list(nominal.limit_steps("Phi", 300.0)[0]) == [0.0, 300.0]


def test_a_short_run_is_not_blown_up_to_round_off(tmp_path, captured, real_ssp):
    plots.plot_all([_run(real_ssp, "I", "baseline", 10.0)], tmp_path)
    err = captured["fig05_I_tracking.png"].axes[3]  # gamma error: 1e-15 noise
    lo, hi = err.get_ylim()
    assert hi - lo >= 2 * plots.MIN_HALF_SPAN["deg"] * 0.999


def test_severity_maps_fit_show_n_and_are_readable(tmp_path, captured):
    defn = severity.load_definition()
    rows = []
    rn, cn = defn.rows.name, defn.columns.name
    for st in defn.settings:
        for ctrl in ("baseline", "augmented", "augmented-sat"):
            for i, rv in enumerate(defn.rows.values):
                for j, cv in enumerate(defn.columns.values):
                    runs, held = 5, (i + j) % 6
                    held = min(held, runs)
                    lost = runs - held
                    rows.append({"setting": st.name, "controller": ctrl, rn: f"{rv:g}",
                                 cn: f"{cv:g}", "runs": runs, "holds": held,
                                 "fraction_holds": f"{held / runs:.3f}", "lost": lost,
                                 "departed": lost, "authority_limited": lost if j % 2 else 0,
                                 "errors": 0, "median_gamma_Linf_deg":
                                 "" if held == 0 else f"{0.01 * (i + 1):.4f}"})
    paths = severity.plot_maps(defn, rows, tmp_path)
    assert paths and all(p.with_suffix(".svg").is_file() for p in paths)
    for name, fig in captured.items():
        assert _outside(fig) == [], name
        texts = [t for ax in fig.axes for t in ax.texts]
        assert all(t.get_fontsize() >= 8 for t in texts), name
        assert any(t.get_text().startswith("0/5") for t in texts), name  # n per cell
        assert all(t.get_color() == "white" for t in texts
                   if t.get_text().startswith("0/5")), name  # readable on dark red
        assert "of runs (n)" in fig._suptitle.get_text().replace("\n", " "), name


def test_fit_texts_wraps_a_title_wider_than_the_figure():
    plt = plots._pyplot()
    fig, ax = plt.subplots(figsize=(4, 3), layout="constrained")
    fig.suptitle("a very long title " * 12)
    ax.set_title("another long axes title " * 6)
    assert _outside(fig)
    plots.fit_texts(fig)
    assert _outside(fig) == [] and "\n" in fig._suptitle.get_text()
    plt.close(fig)
    assert math.isclose(plots.DPI, 150) or plots.DPI > 150


def test_box_plots_mark_losses_and_their_labels_do_not_collide(tmp_path, captured):
    from types import SimpleNamespace

    from cosim.study import box_plots
    from cosim.study.montecarlo import METRIC_COLUMNS, UNITS

    rng = np.random.default_rng(2)

    def runs(n_hold: int, n: int = 5) -> list[SimpleNamespace]:
        return [SimpleNamespace(holds=i < n_hold, status="ok" if i < n_hold else "unstable",
                                metrics={f"{v}_{m}": float(rng.random())
                                         for v, m in METRIC_COLUMNS}) for i in range(n)]

    groups = {"VI": {"baseline": runs(0), "augmented": runs(5), "augmented-sat": runs(3)}}
    paths = box_plots.plot_boxes(groups, METRIC_COLUMNS, UNITS, tmp_path)
    assert [p.name for p in paths] == ["box_VI.png"] and (tmp_path / "box_VI.svg").is_file()
    fig = captured["box_VI.png"]
    assert _outside(fig) == []
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        texts = [t.get_text() for t in ax.texts]
        assert texts == ["all 5 lost"]
        boxes = [ax.get_xticklabels()[i].get_window_extent(renderer) for i in range(3)]
        assert all(a.x1 <= b.x0 for a, b in zip(boxes, boxes[1:], strict=False)), \
            "tick labels overlap"
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert labels == ["baseline\n0/5 hold", "augmented\n5/5 hold", "augmented-sat\n3/5 hold"]


def test_the_same_figure_gives_the_same_svg_bytes(tmp_path):
    """Fixed SVG ids (``svg.hashsalt``) and no date: a regenerated figure that did not change
    leaves its committed SVG unchanged."""
    plt = plots._pyplot()
    written = []
    for name in ("a.png", "b.png"):
        fig, ax = plt.subplots(figsize=(4, 3))
        ax.plot([0, 1, 2], [0, 1, 0], label="x")
        ax.legend()
        ax.set_title("t")
        written.append(plots._save(fig, tmp_path / name).with_suffix(".svg").read_bytes())
    assert written[0] == written[1] and b"<dc:date>" not in written[0]


def test_no_configuration_is_drawn_in_the_red_of_the_limits_and_losses():
    from matplotlib.colors import to_rgb

    reds = [to_rgb(c) for c in ("firebrick", "red")]
    for ctrl, color in plots.COLORS.items():
        rgb = to_rgb(color)
        assert all(math.dist(rgb, red) > 0.35 for red in reds), (ctrl, color)

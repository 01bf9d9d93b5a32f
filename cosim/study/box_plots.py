"""Box plots of a Monte-Carlo campaign: ``OUT/montecarlo/box_<scenario>.png`` (and ``.svg``).

One panel per tracking metric (eq. 28), the configurations side by side, each box over the runs
that hold (docs/judgment.md). Below each box its label, on two lines so that neighbours never
collide: the configuration and ``k/n hold``. A configuration whose runs are all lost has no box:
its place says ``all n lost`` in red instead of an empty frame.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cosim.study.plots import _pyplot, _save


def plot_boxes(groups: Mapping[str, Mapping[str, Sequence[Any]]],
               metrics: Sequence[tuple[str, str]], units: Mapping[str, str], out: Path
               ) -> list[Path]:
    """Draw one figure per scenario.

    Parameters
    ----------
    groups : mapping
        Scenario to configuration (in display order) to its runs (``holds``, ``status`` and a
        ``metrics`` mapping ``"{var}_{metric}"`` to value: :class:`cosim.study.montecarlo.RunRow`).
    metrics : sequence of (variable, metric)
        The panels.
    units : mapping
        Displayed unit of each variable.
    out : Path
        The directory of the files.

    Returns
    -------
    list of Path
        The PNG files.
    """
    plt = _pyplot()
    paths = []
    for scen, by_ctrl in groups.items():
        ctrls = list(by_ctrl)
        width = max(11.0, len(metrics) * (1.3 * len(ctrls) + 0.9))
        fig, axes = plt.subplots(1, len(metrics), figsize=(width, 4.2), squeeze=False,
                                 layout="constrained")
        for ax, (v, m) in zip(axes[0], metrics, strict=True):
            data, labels, notes = [], [], []
            for c in ctrls:
                runs = by_ctrl[c]
                finished = [r for r in runs if r.status != "error"]
                vals = [r.metrics[f"{v}_{m}"] for r in finished if r.holds
                        and math.isfinite(r.metrics.get(f"{v}_{m}", math.nan))]
                data.append(vals)
                labels.append(f"{c}\n{len(vals)}/{len(finished)} hold")
                notes.append(len(finished) - len(vals))
            drawn = [i for i, d in enumerate(data) if d]
            if drawn:
                ax.boxplot([data[i] for i in drawn], positions=[i + 1 for i in drawn],
                           whis=(5, 95), showfliers=True, widths=0.5)
            ax.set_xlim(0.4, len(ctrls) + 0.6)
            ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
            for i, lost in enumerate(notes):
                if not data[i]:
                    ax.text(i + 1, 0.5, f"all {lost} lost", transform=ax.get_xaxis_transform(),
                            ha="center", va="center", color="firebrick", fontsize=9,
                            fontweight="bold")
            sym = {"V": "V", "gamma": r"\gamma"}.get(v, v)
            ax.set_title(f"$E_{{{m}}}({sym})$ [{units[v]}]", fontsize=10)
            ax.grid(True, axis="y", alpha=0.3)
        n = max(len(rs) for rs in by_ctrl.values())
        fig.suptitle(f"Scenario {scen}: tracking metrics of the runs that hold, {n} seeds per "
                     "configuration (boxes: quartiles; whiskers: 5th-95th percentile)",
                     fontsize=11)
        paths.append(_save(fig, out / f"box_{scen}.png"))
    return paths

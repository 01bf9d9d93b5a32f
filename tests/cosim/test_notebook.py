"""``docs/api-tour.ipynb`` executes: every code cell, in order, in one namespace (as a kernel
runs them), on the built system; what the cells claim is then checked on their results."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

NOTEBOOK = Path(__file__).resolve().parents[2] / "docs" / "api-tour.ipynb"


def test_the_api_tour_notebook_executes(build_dir, monkeypatch):
    matplotlib.use("Agg")
    monkeypatch.chdir(NOTEBOOK.parents[1])  # a kernel started in the checkout
    cells = json.loads(NOTEBOOK.read_text())["cells"]
    code = ["".join(c["source"]) for c in cells if c["cell_type"] == "code"]
    assert len(code) >= 5
    ns: dict[str, object] = {}
    for i, src in enumerate(code):
        exec(compile(src, f"{NOTEBOOK.name} cell {i}", "exec"), ns)  # noqa: S102
    sim, sims, df = ns["sim"], ns["sims"], ns["df"]
    assert sim.status == "ok" and sim.verdict == "holds"
    html = sim._repr_html_()
    assert "verdict" in html and "holds" in html and "ft/s" in html and "<table>" in html
    assert len(repr(sim)) < 400  # a line, not the arrays
    assert [s.name for s in sims] == ["I_baseline", "I_augmented", "I_augmented-sat"]
    assert all(s.status == "ok" for s in sims)
    assert sims[1].metrics == sim.metrics  # the same run, in a batch or alone
    fig = ns["fig"]
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels[:3] == ["I_baseline", "I_augmented", "I_augmented-sat"]
    assert list(df.index[:2]) == [0.0, 0.01] and df.attrs["units"]["gamma"] == "rad"

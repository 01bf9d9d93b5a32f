"""An SSD that disagrees with its units is refused before anything runs (cosim/README.md,
"Validation").

Each case is a copy of the project's ``build/HypersonicL1.ssp`` whose ``SystemStructure.ssd`` is
edited (a connection or a connector declaration changed), run through the CLI with both engines
(the FMI engine checks against the FMUs' model descriptions, ``--engine direct`` against the core
blocks' declarations): exit 2, no traceback, one line naming the SSP and the connection or the
connector, nothing simulated, the ``--out`` path never created, the private ``TMPDIR`` empty.
A ``--set`` of a component that the selected configuration drops is refused the same way.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import pytest
from _input_helpers import rezip
from harness import assert_clean_exit, run_cli

SSD = "SystemStructure.ssd"
#: The connection that carries the pitch augmentation to the baseline (the one most cases edit).
PITCH = ('startElement="L1Pitch" startConnector="delta_e_a" endElement="BaselineController" '
         'endConnector="delta_e_a"')


def _replace(old: str, new: str) -> Callable[[str], str]:
    """An edit of the SSD text replacing ``old`` (which must occur exactly once) by ``new``."""
    def edit(text: str) -> str:
        assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times in the SSD"
        return text.replace(old, new)
    return edit


def _connection(start: str, end: str) -> str:
    """The attributes of a connection ``A.x -> B.y``."""
    (a, x), (b, y) = start.split(".", 1), end.split(".", 1)
    return (f'startElement="{a}" startConnector="{x}" endElement="{b}" '
            f'endConnector="{y}"')


def _rewire(start: str, end: str) -> Callable[[str], str]:
    """Replace the pitch connection by ``start -> end``."""
    return _replace(PITCH, _connection(start, end))


def _connector(name: str, kind: str, kind_type: str = "Real") -> str:
    """An ``ssd:Connector`` declaration."""
    return f'<ssd:Connector name="{name}" kind="{kind}"><ssc:{kind_type}/></ssd:Connector>'


def _declare(component: str, *connectors: str) -> Callable[[str], str]:
    """Add connector declarations at the top of ``component``'s ``ssd:Connectors`` (the packed
    component carries its description and further attributes: matched up to its ``>``)."""
    head = re.compile(f'<ssd:Component name="{component}"[^>]*>\\s*<ssd:Connectors>')

    def edit(text: str) -> str:
        found = head.findall(text)
        assert len(found) == 1, f"{head.pattern!r} occurs {len(found)} times in the SSD"
        return text.replace(found[0], found[0] + "".join(connectors))
    return edit


def _both(*edits: Callable[[str], str]) -> Callable[[str], str]:
    def edit(text: str) -> str:
        for e in edits:
            text = e(text)
        return text
    return edit


CASES = [
    # (id, edit of the SSD text, words of the one stderr line)
    ("unknown end connector",
     _both(_rewire("L1Pitch.delta_e_a", "BaselineController.nosuch"),
           _declare("BaselineController", _connector("nosuch", "input"))),
     ["connection L1Pitch.delta_e_a -> BaselineController.nosuch",
      "BaselineController has no variable nosuch"]),
    ("unknown start connector",
     _both(_rewire("L1Pitch.nosuch", "BaselineController.delta_e_a"),
           _declare("L1Pitch", _connector("nosuch", "output"))),
     ["connection L1Pitch.nosuch -> BaselineController.delta_e_a",
      "L1Pitch has no variable nosuch"]),
    ("from an input",
     _rewire("L1Pitch.q", "BaselineController.delta_e_a"),
     ["connection L1Pitch.q -> BaselineController.delta_e_a", "L1Pitch.q is an input",
      "starts at an output or a calculated parameter"]),
    ("into an output",
     _rewire("L1Pitch.delta_e_a", "HypersonicVehicle.V"),
     ["connection L1Pitch.delta_e_a -> HypersonicVehicle.V", "HypersonicVehicle.V is an output",
      "ends at an input"]),
    ("output into a parameter",
     _both(_rewire("L1Pitch.delta_e_a", "BaselineController.alpha_trim"),
           _declare("BaselineController",
                    _connector("alpha_trim", "parameter"))),
     ["connection L1Pitch.delta_e_a -> BaselineController.alpha_trim",
      "BaselineController.alpha_trim is a parameter", "not by the output L1Pitch.delta_e_a"]),
    ("Real into a Boolean",
     _both(_rewire("HypersonicVehicle.alpha_trim", "L1Pitch.accumulator"),
           _declare("HypersonicVehicle",
                    _connector("alpha_trim", "calculatedParameter")),
           _declare("L1Pitch", _connector("accumulator", "parameter", "Boolean"))),
     ["connection HypersonicVehicle.alpha_trim -> L1Pitch.accumulator",
      "HypersonicVehicle.alpha_trim is Real but L1Pitch.accumulator is Boolean"]),
    ("SSD connector type",
     # the packed SSD carries the unit of the connector (cosim/system/ssd_units.py)
     _replace('<ssd:Connector name="delta_e_a" kind="output"><ssc:Real unit="rad"/>',
              '<ssd:Connector name="delta_e_a" kind="output"><ssc:Boolean/>'),
     ["component L1Pitch: connector delta_e_a is declared Boolean but L1Pitch.delta_e_a is "
      "Real"]),
    ("SSD connector kind",
     _replace('<ssd:Connector name="delta_e_a" kind="output">',
              '<ssd:Connector name="delta_e_a" kind="input">'),
     ["component L1Pitch: connector delta_e_a is declared input but L1Pitch.delta_e_a is "
      "an output"]),
    ("SSD connector the unit lacks",
     _declare("L1Pitch", _connector("ghost", "output")),
     ["component L1Pitch: connector ghost is declared but L1Pitch has no variable ghost"]),
    ("unknown component",
     _replace(PITCH, PITCH.replace('startElement="L1Pitch"', 'startElement="L1Pitchh"')),
     ["connection L1Pitchh.delta_e_a -> BaselineController.delta_e_a",
      "unknown start element 'L1Pitchh'"]),
]


@pytest.fixture(scope="module")
def bad_ssps(real_ssp: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One edited copy of the project's SSP per case, ``<dir>/x.ssp``."""
    data = real_ssp.read_bytes()
    out = {}
    for name, edit, _words in CASES:
        path = tmp_path_factory.mktemp(name.replace(" ", "-")) / "x.ssp"
        path.write_bytes(rezip(data, {SSD: lambda b, e=edit: e(b.decode()).encode()}))
        out[name] = path
    return out


@pytest.mark.parametrize("engine", ["fmi", "direct"])
@pytest.mark.parametrize("name, words", [(n, w) for n, _e, w in CASES],
                         ids=[n for n, _e, _w in CASES])
def test_bad_system_is_refused_up_front(bad_ssps: dict[str, Path], tmp_path: Path, engine: str,
                                        name: str, words: list[str]):
    ssp, out, tmp = bad_ssps[name], tmp_path / "out", tmp_path / "tmp"
    proc = run_cli(["--ssp", ssp, "--engine", engine, "--scenarios", "I", "--controllers",
                    "augmented", "--t-end", "0.05", "--no-plots", "--out", out], tmp)
    line = assert_clean_exit(proc, 2, [f"cosim/run.py: error: {ssp}: ", *words], tmpdir=tmp)
    assert len([ln for ln in proc.stderr.splitlines() if ln.strip()]) == 1, proc.stderr
    assert "\n" not in line
    assert not out.exists(), "a refused batch created its --out"


def test_the_shipped_systems_pass_the_checks(real_ssp: Path):
    """The checks accept both systems the project ships, with either engine."""
    from cosim.study import api

    for ssp in (real_ssp, real_ssp.with_name("HypersonicL1Delay.ssp")):
        for engine in ("fmi", "direct"):
            specs, _ = api.plan(["I"], ["augmented"], t_end=0.05, ssp=ssp, engine=engine)
            assert len(specs) == 1


@pytest.mark.parametrize("engine", ["fmi", "direct"])
def test_set_of_a_component_the_configuration_drops(real_ssp: Path, tmp_path: Path,
                                                    engine: str):
    """``--controllers baseline --set L1Pitch.k=5``: the baseline has no L1 units, so the value
    would change nothing; refused, not ignored."""
    out, tmp = tmp_path / "out", tmp_path / "tmp"
    proc = run_cli(["--ssp", real_ssp, "--engine", engine, "--scenarios", "I", "--controllers",
                    "baseline", "--set", "L1Pitch.k=5", "--t-end", "0.05", "--no-plots",
                    "--out", out], tmp)
    assert_clean_exit(proc, 2, ["cosim/run.py: error: --set L1Pitch.k=5: L1Pitch is not part "
                                "of the baseline configuration (dropped)"], tmpdir=tmp)
    assert len([ln for ln in proc.stderr.splitlines() if ln.strip()]) == 1, proc.stderr
    assert not out.exists()

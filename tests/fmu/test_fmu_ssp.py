"""The SSP system: SSD connections against the built FMUs, archive layout."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

from fmu_harness import MODELS

import build_fmus

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
#: The units of the shipped system (read from its SSD; every one is a declared unit).
SYSTEM = tuple(build_fmus.ssd_models(build_fmus.SSD_SOURCE))

#: docs/spec.md, section 1 wiring, (start component, connector) -> set of (end component, connector)
EXPECTED = {
    ("ReferenceGenerator", "V_ref"): {("BaselineController", "V_ref"), ("L1Velocity", "V_ref")},
    ("ReferenceGenerator", "gamma_ref"): {("BaselineController", "gamma_ref"),
                                          ("L1FlightPath", "gamma_ref")},
    ("HypersonicVehicle", "V"): {("BaselineController", "V"), ("L1Velocity", "V"),
                                 ("L1FlightPath", "V"), ("L1Pitch", "V")},
    ("HypersonicVehicle", "gamma"): {("BaselineController", "gamma"), ("L1FlightPath", "gamma")},
    ("HypersonicVehicle", "theta"): {("BaselineController", "theta")},
    ("HypersonicVehicle", "q"): {("BaselineController", "q"), ("L1Pitch", "q")},
    ("HypersonicVehicle", "alpha"): {("L1Velocity", "alpha"), ("L1FlightPath", "alpha")},
    ("HypersonicVehicle", "h"): {("L1Velocity", "h"), ("L1FlightPath", "h"), ("L1Pitch", "h")},
    ("HypersonicVehicle", "Phi"): {("L1Velocity", "Phi"), ("L1FlightPath", "Phi")},
    ("L1FlightPath", "q_c"): {("L1Pitch", "q_c")},
    ("L1Velocity", "Phi_a"): {("BaselineController", "Phi_a")},
    ("L1Pitch", "delta_e_a"): {("BaselineController", "delta_e_a")},
    # the commands also go back to the L1 units and the pitch hedge to the flight-path unit
    # (read only with saturation_aware = true)
    ("BaselineController", "Phi_c"): {("HypersonicVehicle", "Phi_c"), ("L1Velocity", "Phi_c")},
    ("BaselineController", "delta_e_c"): {("HypersonicVehicle", "delta_e_c"),
                                          ("L1Pitch", "delta_e_c"), ("L1Velocity", "delta_e_c")},
    ("L1Pitch", "q_h"): {("L1FlightPath", "q_h")},
}


def _connections():
    root = ET.parse(build_fmus.SSD_SOURCE).getroot()
    out: dict[tuple[str, str], set[tuple[str, str]]] = {}
    for c in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS):
        out.setdefault((c.get("startElement"), c.get("startConnector")), set()).add(
            (c.get("endElement"), c.get("endConnector")))
    return out


def test_ssd_connections_match_fmus(built_fmus):
    assert build_fmus.check_ssd(build_fmus.SSD_SOURCE, built_fmus) == []


def test_ssd_connections_reference_existing_variables_with_matching_causality(built_fmus):
    causality = {m: build_fmus.fmu_variables(p) for m, p in built_fmus.items()}
    for (src, out), ends in _connections().items():
        assert causality[src].get(out) == "output", (src, out)
        for dst, inp in ends:
            assert causality[dst].get(inp) == "input", (dst, inp)


def test_ssd_wiring_is_the_specified_one():
    assert _connections() == EXPECTED


def test_the_system_is_made_of_declared_units():
    assert set(SYSTEM) <= set(MODELS) and len(SYSTEM) == 6


def test_every_input_of_the_system_is_driven(built_fmus):
    driven = {end for ends in _connections().values() for end in ends}
    for model, path in ((m, built_fmus[m]) for m in SYSTEM):
        for name, causality in build_fmus.fmu_variables(path).items():
            if causality == "input":
                assert (model, name) in driven, f"{model}.{name} is not connected"


def test_ssp_archive_layout(built_fmus):
    """The SSD, the FMUs, and the parameter sets and variants generated from the current
    ``scenarios.toml`` (``cosim.study.parameter_sets``), byte for byte."""
    from cosim.study import parameter_sets

    model_of = {c: c for c in SYSTEM}
    sets = parameter_sets.archive_members(
        build_fmus.SSD_SOURCE, parameter_sets.fmu_variable_types(built_fmus, model_of))
    with zipfile.ZipFile(build_fmus.SSP_FILE) as z:
        names = set(z.namelist())
        assert names == ({"SystemStructure.ssd"} | {f"resources/{m}.fmu" for m in SYSTEM}
                         | set(sets))
        fmus = {m: built_fmus[m] for m in SYSTEM}
        # the source described by its FMUs and with their units (build_fmus.packed_ssd: the
        # two steps are tested in tests/units and tests/cosim/test_ssd_units.py), the variants too
        assert z.read("SystemStructure.ssd") == build_fmus.packed_ssd(
            build_fmus.SSD_SOURCE.read_bytes(), fmus)
        for name, data in sets.items():
            assert z.read(name) == (build_fmus.packed_ssd(data, fmus) if name.endswith(".ssd")
                                    else data), name
        for m in SYSTEM:
            assert z.read(f"resources/{m}.fmu") == built_fmus[m].read_bytes()


def test_ssd_reads_with_fmpy(built_fmus):
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(build_fmus.SSP_FILE))
    assert {c.name for c in ssd.system.elements} == set(SYSTEM)
    assert len(ssd.system.connections) == sum(len(v) for v in EXPECTED.values())


def test_libcosim_runs_the_ssp(built_fmus, tmp_path):
    """A third-party engine (libcosim) loads the packed system and keeps the trimmed cruise."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    with zipfile.ZipFile(build_fmus.SSP_FILE) as z:
        z.extractall(tmp_path)
    ex = CosimExecution.from_ssp_file(ssp_path=str(tmp_path), step_size=int(1e7))
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    assert set(index) == set(SYSTEM)
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    assert ex.simulate_until(target_time=int(1e9))
    vehicle = build_fmus.fmu_variables(built_fmus["HypersonicVehicle"])
    vr = {name: i for i, name in enumerate(vehicle)}  # value reference = position
    V, gamma = obs.last_real_values(slave_index=index["HypersonicVehicle"],
                                    variable_references=[vr["V"], vr["gamma"]])
    assert abs(V - 7702.0808) < 1e-3 and abs(gamma) < 1e-6

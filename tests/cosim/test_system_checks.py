"""The system checks of :mod:`cosim.cli.validation` in-process: the rules the shipped FMUs cannot
provoke through an SSD edit (they have no Integer or Boolean outputs, no local variables), and
that both engines see the same variables (tests/faults/test_system_faults.py runs the CLI)."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import pytest

from cosim.cli import validation as check
from cosim.cli.validation import Port
from cosim.engine import direct
from cosim.study import api
from cosim.system.ssp import Component, Connection, SSPError, SystemDescription

PORTS = {
    "A": {"y": Port("output", "Real"), "n": Port("output", "Integer"),
          "b": Port("output", "Boolean"), "c": Port("calculatedParameter", "Real"),
          "x": Port("local", "Real"), "t": Port("independent", "Real")},
    "B": {"u": Port("input", "Real"), "m": Port("input", "Integer"),
          "ub": Port("input", "Boolean"), "p": Port("parameter", "Real"),
          "z": Port("calculatedParameter", "Real")},
}


def _system(*connections: str, connectors: dict | None = None,
            types: dict | None = None) -> SystemDescription:
    comps = tuple(Component(n, f"resources/{n}.fmu", Path(f"{n}.fmu"), n,
                            dict((connectors or {}).get(n, {})),
                            connector_types=dict((types or {}).get(n, {}))) for n in "AB")
    conns = []
    for text in connections:
        start, end = text.split(" -> ")
        (a, x), (b, y) = start.split("."), end.split(".")
        conns.append(Connection(a, x, b, y))
    return SystemDescription("s", Path("s.ssp"), comps, tuple(conns))


@pytest.mark.parametrize("connection, words", [
    ("A.n -> B.m", "A.n and B.m are Integer: the master exchanges Real values only"),
    ("A.b -> B.ub", "are Boolean"),
    ("A.b -> B.u", "A.b is Boolean but B.u is Real"),
    ("A.y -> B.m", "A.y is Real but B.m is Integer"),
    ("A.x -> B.u", "A.x is a local variable; a connection starts at an output"),
    ("A.t -> B.u", "A.t is the independent variable"),
    ("A.y -> B.z", "B.z is a calculated parameter; a connection ends at an input"),
    ("A.y -> B.p", "B.p is a parameter, set once at initialization"),
    ("A.y -> B.nope", "B has no variable nope"),
])
def test_connection_rules(connection: str, words: str):
    with pytest.raises(SSPError) as info:
        check.check_system(_system(connection), PORTS)
    assert str(info.value).startswith(f"s.ssp: connection {connection}: "), info.value
    assert words in str(info.value)


def test_connections_that_pass():
    check.check_system(_system("A.y -> B.u", "A.c -> B.p", "A.c -> B.u"), PORTS)


def test_connector_declarations():
    check.check_system(_system(connectors={"A": {"y": "output", "c": "unspecified"}},
                               types={"A": {"y": "Real"}}), PORTS)
    with pytest.raises(SSPError, match="connector y is declared parameter but A.y is an "
                                       "output"):
        check.check_system(_system(connectors={"A": {"y": "parameter"}}), PORTS)
    with pytest.raises(SSPError, match="connector n is declared Real but A.n is Integer"):
        check.check_system(_system(connectors={"A": {"n": "output"}},
                                   types={"A": {"n": "Real"}}), PORTS)


def test_the_ssd_connector_types_are_read(real_ssp: Path):
    system, _ = direct.describe(str(real_ssp))
    vehicle = system.component("HypersonicVehicle")
    assert vehicle.connector_types["V"] == "Real"
    assert set(vehicle.connector_types) == set(vehicle.connectors)


def test_both_engines_see_the_same_variables(real_ssp: Path):
    """What ``--engine direct`` checks against (the core blocks' declarations) is what the FMUs
    declare, for every unit of both shipped systems."""
    from fmpy import read_model_description

    for ssp in (real_ssp, real_ssp.with_name("HypersonicL1Delay.ssp")):
        system, _ = direct.describe(str(ssp))
        fmi = {}
        with zipfile.ZipFile(ssp) as z:
            for c in system.components:
                md = read_model_description(io.BytesIO(z.read(c.source)))
                fmi[c.name] = check.fmu_ports(md)
        assert api.unit_ports(system, "direct") == fmi

"""The stored solver results of :mod:`hsvl1.solver_cache`: a hit is the stored value bit for bit
and the solver's own answer to round-off (bit for bit only on a CPU like the recording one:
tests/cosim/test_solver_cache_update.py), the design uses it, and anything else is solved."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from hsvl1 import solver_cache
from hsvl1.baseline import design_baseline, design_problem
from hsvl1.parameters import CruiseCondition, VehicleParameters
from hsvl1.trim import solve_trim


def test_a_hit_is_the_solver_result_and_the_design_uses_it():
    from scipy.linalg import expm
    from scipy.signal import place_poles

    A, B, poles = design_problem()
    K = place_poles(A, B, np.asarray(poles)).gain_matrix
    hit = solver_cache.place(A, B, poles)
    key = solver_cache.problem_key("place_poles", [A, B, np.asarray(poles)])
    assert hit.tobytes() == solver_cache.read()["place_poles"][key].tobytes()
    assert np.max(np.abs(hit - K)) <= 1e-13 * np.max(np.abs(K))
    assert design_baseline().K.tobytes() == hit.tobytes()
    M = np.array([[-0.5, 1.0], [0.0, -2.0]]) * 0.01
    assert np.max(np.abs(solver_cache.expm(M) - expm(M))) <= 1e-15


def _nominal_trim_problem():
    cc = CruiseCondition()
    return cc.V_init, cc.h_init, cc.gamma_init, VehicleParameters.nominal()


def test_misses_are_solved(tmp_path):
    from scipy.linalg import expm

    M = np.array([[0.0, 1.0], [-3.0, -0.7]])
    bad = tmp_path / "cache.toml"
    # a missing, an unreadable and a malformed file: solved
    assert solver_cache.expm(M, bad).tobytes() == expm(M).tobytes()
    for text in ("this is [ not toml", "expm = 3\n",
                 f'[expm.{solver_cache.problem_key("expm", [M])}]\nvalue = [["0x1p+0"]]\n'):
        solver_cache.forget()
        bad.write_text(text)
        assert solver_cache.expm(M, bad).tobytes() == expm(M).tobytes(), text
    # a written file is read back bit for bit; another problem is another key
    solver_cache.forget()
    with solver_cache.recording() as record:
        solver_cache.expm(M)
    path = solver_cache.write(record, tmp_path / "new.toml")
    assert solver_cache.read(path)["expm"][solver_cache.problem_key("expm", [M])].tobytes() \
        == expm(M).tobytes()
    assert solver_cache.problem_key("expm", [M]) != solver_cache.problem_key("expm", [2 * M])


def test_the_versions_are_part_of_the_key(monkeypatch):
    M = np.eye(2)
    key = solver_cache.problem_key("expm", [M])
    monkeypatch.setattr(solver_cache, "_versions_text", [b"scipy 0.0 numpy 0.0"])
    assert solver_cache.problem_key("expm", [M]) != key


def test_a_stored_trim_is_used_only_if_it_trims_the_current_model(tmp_path, monkeypatch):
    V, h, gamma, c = _nominal_trim_problem()
    good = solve_trim(V, h, gamma, c)
    with solver_cache.recording() as record:
        solve_trim(V, h, gamma, c)
    (key,) = record["trim"]
    # a tampered value under the right key: not accepted, solved afresh (same answer)
    record["trim"][key] = record["trim"][key] * (1.0 + 1e-6)
    path = solver_cache.write(record, tmp_path / "tampered.toml")
    monkeypatch.setattr(solver_cache, "CACHE_FILE", path)
    assert solver_cache.read()["trim"][key].tobytes() == record["trim"][key].tobytes()
    again = solve_trim(V, h, gamma, c)
    assert (again.alpha, again.Phi, again.delta_e) == (good.alpha, good.Phi, good.delta_e)


def test_another_model_or_condition_is_another_trim_key():
    V, h, gamma, c = _nominal_trim_problem()
    with solver_cache.recording() as record:
        solve_trim(V, h, gamma, c)
        solve_trim(V + 10.0, h, gamma, c)
        solve_trim(V, h, gamma, replace(c, CM_a=c.CM_a * 1.01))
    assert len(record["trim"]) == 3


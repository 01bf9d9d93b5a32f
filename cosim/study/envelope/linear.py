"""Linear gain, phase and delay margins of the complete sampled loop.

The loop is the one the master runs (:mod:`cosim.engine.direct`: same SSD, same core blocks, same
Gauss-Seidel execution order, communication step ``T_s = 0.01 s``), with the reference generator
held at its initial outputs. Its state ``x_k`` is every float of the blocks' ``get_state`` (vehicle
with actuators and flexible modes, baseline, the three L1 augmenters) plus the signal vector. One
plant input (``Phi_c`` or ``delta_e_c`` of the vehicle) is broken: the vehicle receives ``u_k``
instead of the baseline's command ``y_k``. Central finite differences of the one-step map
``x_{k+1} = F(x_k, u_k)``, ``y_k = G(x_k)`` around the closed-loop equilibrium give the discrete
model ``(A, B, C)``; the loop transfer in the negative-feedback convention of python-control is
``L(z) = -C (zI - A)^{-1} B`` (closing ``u = y`` is ``1 + L = 0``).

Margins: ``control.stability_margins`` on the loop's frequency response
(``control.frd``, 4000 log-spaced points from 1e-4 rad/s to the Nyquist frequency pi/T_s; the
polynomial method is meaningless at 40-100 states). Gain margins [dB] above and below (an
open-loop unstable loop, e.g. ``delta_e`` with the unstable short period, has a lower one); the
smallest phase margin [deg] at its gain crossover ``w_c`` [rad/s]; the delay margin
``min_i PM_i [rad] / w_i`` over every gain crossover [s] and in communication steps (``/ T_s``).
``delay_both_steps``: the smallest whole-step transport delay on *both* plant inputs at once that
puts an eigenvalue of the linear loop outside the unit circle (:func:`linear_delay_steps`), the
quantity comparable with the simulated transport-delay margin. Redundant copies in ``x``
(signals overwritten before they are read) add eigenvalues at ``z = 0`` only; entries the step
never changes (parameters, the held reference) are removed (:func:`drop_constant_states`).
Closed-loop stability: no eigenvalue of ``A + B C`` with ``|z| > 1 + NEUTRAL_TOL``; the augmented
loop has neutral modes at ``z = 1`` (altitude is not regulated once the L1 loops integrate the
gamma and V errors; the absolute ``theta_c`` is consumed only through ``q_c``).

Conditions (:data:`CONDITIONS`): nominal, and the corners ``results/design.md`` sections 3-4 name
(m and Iyy -25 %, scenario IV's box; CM_a +30 % with c_e -30 %, 3-sigma pitch aerodynamics).
Equations: the vehicle eqs. 1-5 with actuators (docs/spec.md, section 2), baseline eqs. 10-11, L1
eqs. 16-21, as
implemented by the core blocks; nothing here re-implements them.
"""

from __future__ import annotations

import csv
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control
import numpy as np

from cosim.engine.direct import BlockDriver, block_class, unit_info
from cosim.engine.schedule import (
    StepError,
    apply_free_inputs,
    build_schedule,
    initialize,
    resolve_start_values,
)
from cosim.study.scenarios import SCENARIO_FILE, load_scenarios
from cosim.system.ssp import load_system
from unitdecl import components_dir

#: Communication step = L1 sample period (seed 3.2.2) [s].
T_S = 0.01
#: The full system (augmented), in the checkout's ``components/``; the baseline drops the three L1
#: components.
SSD_NAME = "HypersonicL1.ssd"


def _setup() -> tuple[str, frozenset[str], dict[str, dict[str, float]]]:
    """``[linear_margins]`` of ``cosim/study/scenarios.toml`` (the model names are data):
    the plant whose inputs are broken, the held units, and the conditions."""
    with open(SCENARIO_FILE, "rb") as fh:
        sec = tomllib.load(fh).get("linear_margins", {})
    try:
        conds = {str(k): {str(n): float(f) for n, f in v.items()}
                 for k, v in sec["conditions"].items()}
        return str(sec["plant"]), frozenset(str(x) for x in sec.get("held", ())), conds
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise LinearMarginError(f"{SCENARIO_FILE.name}: malformed [linear_margins] "
                                f"({exc!r})") from None


#: Loops broken at the plant input: label -> vehicle input name.
LOOPS = {"Phi": "Phi_c", "delta_e": "delta_e_c"}
#: get_state keys that are not dynamic states (clock, counters, random processes, trim record,
#: latched offsets, outputs recomputed from the state).
_SKIP = frozenset({"time", "next_k", "k_next", "processes", "trim", "latch"})
CSV_FIELDS = ("condition", "controller", "loop", "gain_margin_dB", "gain_margin_upper_dB",
              "gain_margin_lower_dB", "phase_margin_deg",
              "crossover_rad_s", "delay_margin_s", "delay_margin_steps", "closed_loop_stable",
              "max_abs_eig", "delay_both_steps", "delay_both_s")


#: |z| up to 1 + NEUTRAL_TOL counts as not unstable: neutral modes at z = 1 within finite-difference
#: error (the augmented loop leaves altitude unregulated and theta_c is consumed only through q_c).
NEUTRAL_TOL = 1e-7


#: Largest relative one-step residual ``|F(x*) - x*| / max(1, |x*|)`` accepted as equilibrium.
EQUILIBRIUM_TOL = 1e-10


class LinearMarginError(ValueError):
    """A condition, controller or loop that cannot be linearized (message names it)."""


#: The plant, the held units and the conditions (``[linear_margins]`` of scenarios.toml).
PLANT, HELD, CONDITIONS = _setup()


#: Conditions: the nominal point and the design corners of ``results/design.md`` sections 3-4
#: (vehicle start values, ``Component.variable``). Scenario IV box: m and Iyy down 25 %;
#: 3-sigma aerodynamics on the pitch moment (CM_a +30 %, c_e -30 %).


@dataclass
class SampledLoop:
    """The sampled loop with one plant input broken, as a numerical one-step map."""

    drivers: list[BlockDriver]
    sig: np.ndarray
    skip: set[str]
    veh_index: int
    cmd_index: tuple[int, ...]

    def _leaves(self) -> list[tuple[int, list[str | int]]]:
        out: list[tuple[int, list[str | int]]] = []

        def walk(i: int, node: Any, path: list[str | int]) -> None:
            if isinstance(node, dict):
                for k in sorted(node):
                    if k in _SKIP or (i == self.veh_index and k == "outputs"):
                        continue
                    walk(i, node[k], path + [k])
            elif isinstance(node, list):
                for j, v in enumerate(node):
                    walk(i, v, path + [j])
            elif isinstance(node, float):
                out.append((i, path))
        for i, d in enumerate(self.drivers):
            walk(i, d.block.get_state(), [])
        return out

    def snapshot(self) -> tuple[list[dict[str, Any]], np.ndarray]:
        """Block states and signal vector."""
        return [d.block.get_state() for d in self.drivers], self.sig.copy()

    def vector(self, snap: tuple[list[dict[str, Any]], np.ndarray]) -> np.ndarray:
        """State vector ``x`` of a snapshot."""
        states, sig = snap
        vals = []
        for i, path in self.leaves:
            node: Any = states[i]
            for p in path:
                node = node[p]
            vals.append(node)
        return np.concatenate([np.asarray(vals, dtype=float), sig])

    def load(self, base: tuple[list[dict[str, Any]], np.ndarray], x: np.ndarray) -> None:
        """Set the blocks and signals to ``x`` (non-state entries from ``base``)."""
        import copy
        states = copy.deepcopy(base[0])
        # x holds the leaves first, then the signals (set below): the zip stops at the leaves
        for (i, path), v in zip(self.leaves, x, strict=False):
            node: Any = states[i]
            for p in path[:-1]:
                node = node[p]
            node[path[-1]] = float(v)
        for d, s in zip(self.drivers, states, strict=True):
            d.block.set_state(s)
        self.sig[:] = x[len(self.leaves):]

    def step(self, u: np.ndarray | None) -> np.ndarray:
        """One communication step with ``u`` at the broken inputs (``None``: loop closed);
        returns the commands ``y`` the vehicle would have received."""
        idx = list(self.cmd_index)
        y = np.full(len(idx), math.nan)
        for i, (d, st) in enumerate(zip(self.drivers, self.steppers, strict=True)):
            if d.name in self.skip:
                continue
            if i == self.veh_index:
                y = self.sig[idx].copy()
                if u is not None:
                    self.sig[idx] = u
            st(0.0)
        return y

    def prepare(self) -> None:
        self.leaves = self._leaves()
        self.steppers = [d.stepper(self.sig, self.sig, T_S) for d in self.drivers]


def build_loop(condition: str, controller: str, loop: str | Sequence[str],
               start_values: Mapping[str, float] | None = None) -> SampledLoop:
    """Assemble the loop of ``controller`` at ``condition`` broken at ``loop``.

    Parameters
    ----------
    condition : str
        A key of :data:`CONDITIONS`; only a label when ``start_values`` is given.
    controller : {"baseline", "augmented"}
    loop : str or sequence of str
        Keys of :data:`LOOPS`: the plant inputs broken (several: a multi-input model).
    start_values : mapping, optional
        ``{"Component.variable": value}`` used instead of the condition's factors.

    Raises
    ------
    LinearMarginError
        Unknown controller, loop or condition, or a block that cannot be built or initialized.
    """
    book = load_scenarios()
    if controller not in book.controllers:
        raise LinearMarginError(f"unknown controller {controller!r} (one of "
                                f"{', '.join(book.controllers)})")
    config = book.controller(controller)
    loops = (loop,) if isinstance(loop, str) else tuple(loop)
    for lp in loops:
        if lp not in LOOPS:
            raise LinearMarginError(f"unknown loop {lp!r} (one of {', '.join(LOOPS)})")
    if start_values is None:
        if condition not in CONDITIONS:
            raise LinearMarginError(f"unknown condition {condition!r} "
                                    f"(one of {', '.join(CONDITIONS)})")
        start_values = {}
        factors = CONDITIONS[condition]
    else:
        factors = {}
    full = load_system(str(components_dir() / SSD_NAME), require_fmus=False)
    drop = config.drop
    system = full.without(drop)
    infos = {c.name: unit_info(c) for c in system.components}
    sched = build_schedule(system, infos)
    values = {**config.start_values, **start_values}  # the configuration's, then the caller's
    if factors:
        veh = infos[PLANT]
        cls = block_class(veh.model_name)
        nominal = {p.name: float(p.start) for p in cls.PARAMETERS}
        for key, f in factors.items():
            values[key] = f * nominal[key.split(".", 1)[1]]
    dropped = tuple(x for c in full.components if c.name in drop for x in (c.name, c.model_name))
    starts = resolve_start_values(system, infos, values, 1, ignore=dropped)
    sig = np.zeros(sched.n_signals)
    apply_free_inputs(sched, starts, sig)
    drivers = []
    try:
        for slots in sched.units:
            ui = slots.info
            params = {k: v for k, v in starts[ui.name].items() if k not in ui.inputs}
            drivers.append(BlockDriver(slots, block_class(ui.model_name), params))
        initialize(drivers, sig, sched.n_signals)
    except StepError as exc:
        raise LinearMarginError(f"{condition}, {controller}: the loop cannot be set up "
                                f"({exc})") from None
    names = [d.name for d in drivers]
    veh_slots = sched.units[names.index(PLANT)]
    cmd = tuple(int(veh_slots.in_idx[list(veh_slots.info.inputs).index(LOOPS[lp])])
                for lp in loops)
    sl = SampledLoop(drivers, sig, set(HELD), names.index(PLANT), cmd)
    sl.prepare()
    return sl


#: ``(x, u) -> (x_next, y)``; ``u = None`` closes the loop.
StepMap = Callable[[np.ndarray, "np.ndarray | None"], tuple[np.ndarray, np.ndarray]]


def one_step_map(sl: SampledLoop) -> StepMap:
    """``(x, u) -> (x_next, y)`` around the loop's current snapshot."""
    base = sl.snapshot()

    def f(x: np.ndarray, u: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        sl.load(base, x)
        y = sl.step(u)
        return sl.vector(sl.snapshot()), y
    return f


def equilibrium(sl: SampledLoop, settle_steps: int = 2, newton: int = 4
                ) -> tuple[np.ndarray, np.ndarray, StepMap]:
    """Closed-loop equilibrium ``x* = F(x*, G(x*))``: a few closed steps (latches set), then
    Newton on the fixed point (least squares where ``A - I`` is singular, e.g. integrators).

    Raises
    ------
    LinearMarginError
        If the relative one-step residual stays above :data:`EQUILIBRIUM_TOL`.
    """
    for _ in range(settle_steps):
        sl.step(None)
    f = one_step_map(sl)
    x = sl.vector(sl.snapshot())
    for _ in range(newton):
        _, y = f(x, None)
        xn, _ = f(x, y)
        r = xn - x
        if np.max(np.abs(r) / np.maximum(1.0, np.abs(x))) < 1e-13:
            break
        A, B, C = jacobians(f, x, y)
        Acl = A + B @ C
        x = x - np.linalg.lstsq(Acl - np.eye(len(x)), r, rcond=None)[0]
    _, y = f(x, None)
    xn, _ = f(x, y)
    if not np.max(np.abs(xn - x) / np.maximum(1.0, np.abs(x))) < EQUILIBRIUM_TOL:
        raise LinearMarginError(
            f"no closed-loop equilibrium found (relative one-step residual "
            f"{np.max(np.abs(xn - x) / np.maximum(1.0, np.abs(x))):.3g} after {newton} Newton "
            f"steps; tolerance {EQUILIBRIUM_TOL})")
    return x, y, f


def jacobians(f: StepMap, x0: np.ndarray,
              u0: np.ndarray, rel_step: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Central differences ``A = dF/dx``, ``B = dF/du``, ``C = dG/dx``."""
    n = len(x0)
    u0 = np.asarray(u0, dtype=float)
    m = len(u0)
    A = np.empty((n, n))
    B = np.empty((n, m))
    C = np.empty((m, n))
    for j in range(n):
        h = rel_step * max(1.0, abs(x0[j]))
        e = np.zeros(n)
        e[j] = h
        xp, yp = f(x0 + e, u0)
        xm, ym = f(x0 - e, u0)
        A[:, j] = (xp - xm) / (2 * h)
        C[:, j] = (yp - ym) / (2 * h)
    for j in range(m):
        h = rel_step * max(1.0, abs(u0[j]))
        e = np.zeros(m)
        e[j] = h
        xp, _ = f(x0, u0 + e)
        xm, _ = f(x0, u0 - e)
        B[:, j] = (xp - xm) / (2 * h)
    return A, B, C


#: Frequency grid of the loop's frequency response: log-spaced from 1e-4 rad/s to just below the
#: Nyquist frequency pi/T_s (the ``poly`` method of python-control forms a polynomial of the
#: 40-100-state loop, which is numerically meaningless at this order).
N_FREQ = 4000


def margins_of(L: control.StateSpace | control.TransferFunction,
               n_freq: int = N_FREQ) -> dict[str, float]:
    """Margins of a discrete loop ``L`` (negative feedback, ``L.dt > 0``).

    ``control.stability_margins`` on ``control.frd(L, omega)``. Returns the gain margin [dB] that
    python-control reports (the crossing nearest 0 dB; negative: a gain *reduction* margin, as for
    an open-loop unstable loop), the upper and lower gain margins [dB] (``inf`` / ``-inf`` where
    there is none), the smallest phase margin [deg] and its crossover [rad/s], and the delay
    margin ``min_i PM_i [rad] / w_i`` over every gain crossover ``w_i`` [s] and in steps
    (``/ L.dt``). No gain crossover: phase and delay margins are ``inf``.

    Raises
    ------
    LinearMarginError
        If ``L`` is not discrete-time with a positive sample time.
    """
    dt = L.dt
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not dt > 0:
        raise LinearMarginError(f"loop must be discrete-time with dt > 0, got dt={dt!r}")
    omega = np.logspace(-4.0, math.log10(math.pi / dt), n_freq + 1)[:-1]
    F = control.frd(L, omega)
    gm_all, pm_all, _, _, wgc_all, _ = control.stability_margins(F, returnall=True)
    gm, pm, _, _, wgc, _ = control.stability_margins(F)
    gm_all = np.atleast_1d(np.asarray(gm_all, dtype=float))
    up = gm_all[gm_all > 1.0]
    lo = gm_all[(gm_all > 0.0) & (gm_all < 1.0)]
    pm_all = np.atleast_1d(np.asarray(pm_all, dtype=float))
    wgc_all = np.atleast_1d(np.asarray(wgc_all, dtype=float))
    ok = np.isfinite(pm_all) & np.isfinite(wgc_all) & (wgc_all > 0)
    if ok.any():
        dms = np.radians(np.mod(pm_all[ok], 360.0)) / wgc_all[ok]   # PM in [0, 360) deg
        dm = float(dms.min())
    else:
        dm = math.inf

    def db(g: float) -> float:
        return 20.0 * math.log10(g)

    return {"gain_margin_dB": db(gm) if np.isfinite(gm) and gm > 0 else math.inf,
            "gain_margin_upper_dB": db(up.min()) if up.size else math.inf,
            "gain_margin_lower_dB": db(lo.max()) if lo.size else -math.inf,
            "phase_margin_deg": float(pm) if ok.any() else math.inf,
            "crossover_rad_s": float(wgc) if ok.any() else math.nan,
            "delay_margin_s": dm, "delay_margin_steps": dm / dt}


def drop_constant_states(A: np.ndarray, B: np.ndarray, C: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Remove entries of ``x`` that the step never changes (row ``j`` of ``[A, B]`` is ``e_j``:
    parameters and held signals, e.g. the reference outputs); they are not states of the loop
    and would add uncontrollable eigenvalues at ``z = 1``."""
    n = len(B)
    eye = np.eye(n)
    const = [j for j in range(n)
             if np.allclose(A[j], eye[j], rtol=0.0, atol=1e-9) and np.all(np.abs(B[j]) <= 1e-9)]
    keep = [j for j in range(n) if j not in set(const)]
    return A[np.ix_(keep, keep)], B[keep], C[:, keep]


def loop_model(condition: str, controller: str, loop: str | Sequence[str]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of the sampled loop broken at ``loop`` (one name or several) around its
    equilibrium; ``B`` is ``(n, m)``, ``C`` is ``(m, n)``."""
    sl = build_loop(condition, controller, loop)
    x, y, f = equilibrium(sl)
    return drop_constant_states(*jacobians(f, x, y))


def delayed_closed_loop(A: np.ndarray, B: np.ndarray, C: np.ndarray, d: int) -> np.ndarray:
    """Closed-loop matrix with ``d`` whole steps of transport delay on every broken input:
    ``u_k = y_{k-d}`` (a shift register of ``d m`` states; ``d = 0``: ``A + B C``)."""
    if d < 0:
        raise LinearMarginError(f"delay must be >= 0 steps, got {d!r}")
    if d == 0:
        return A + B @ C
    n, m = B.shape
    N = n + d * m
    M = np.zeros((N, N))
    M[:n, :n] = A
    M[:n, n + (d - 1) * m:] = B                 # oldest register entry drives the plant
    M[n:n + m, :n] = C                          # newest entry: y_k
    for i in range(1, d):
        M[n + i * m:n + (i + 1) * m, n + (i - 1) * m:n + i * m] = np.eye(m)
    return M


def linear_delay_steps(A: np.ndarray, B: np.ndarray, C: np.ndarray, max_steps: int = 60) -> int:
    """Smallest whole-step delay ``d`` on all broken inputs at once at which the linear loop has
    an eigenvalue outside the unit circle (``max_steps + 1``: none up to ``max_steps``; ``0``:
    unstable without delay). Comparable with the simulated transport-delay margin, which
    delays both commands."""
    for d in range(max_steps + 1):
        if np.abs(np.linalg.eigvals(delayed_closed_loop(A, B, C, d))).max() > 1.0 + NEUTRAL_TOL:
            return d
    return max_steps + 1


def linear_margins(conditions: Sequence[str] = tuple(CONDITIONS),
                   controllers: Sequence[str] | None = None,
                   loops: Sequence[str] = tuple(LOOPS)) -> list[dict[str, Any]]:
    """One row per (condition, controller, loop); see :data:`CSV_FIELDS`. ``controllers``:
    default every configuration of ``scenarios.toml`` (its drops and start values applied)."""
    if controllers is None:
        controllers = tuple(load_scenarios().controllers)
    rows = []
    for cond in conditions:
        for ctrl in controllers:
            both = linear_delay_steps(*loop_model(cond, ctrl, tuple(LOOPS)))
            for lp in loops:
                A, B, C = loop_model(cond, ctrl, lp)
                L = control.ss(A, B, -C, 0.0, T_S)
                eig = np.abs(np.linalg.eigvals(A + B @ C))
                row = {"condition": cond, "controller": ctrl, "loop": lp, **margins_of(L),
                       "closed_loop_stable": bool(eig.max() <= 1.0 + NEUTRAL_TOL),
                       "max_abs_eig": float(eig.max()),
                       "delay_both_steps": both, "delay_both_s": both * T_S}
                rows.append(row)
    return rows


def write_linear_margins(out_dir: str | Path, rows: list[dict[str, Any]] | None = None) -> Path:
    """Write ``OUT/envelope/linear_margins.csv``; returns its path."""
    rows = linear_margins() if rows is None else rows
    path = Path(out_dir) / "envelope" / "linear_margins.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return path

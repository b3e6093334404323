"""Closed loop by a shrinking receding horizon on a Case-2 circuit (thesis 3.3.5).

The circuit has a continuous state c (node voltages, eqs 3.16-3.17) and one mode per
step. At step k the controller measures the mechanical state x(k) of each actuator
(disturbed) and knows the node voltages c(k-1) exactly (they are electrical and the
circuit maps are deterministic); it re-optimises the remaining N - k steps from there
and applies the first mode of the new sequence. The plant sees its node's voltage plus
a constant offset and process noise,

    x(k+1) = A x(k) + B (c_node(k) + d) + w(k),

while the circuit itself is not disturbed (the offset is what the mechanics see, as in
the thesis's input disturbance of 2.5.3, not a change of the charge in the circuit).

Re-solver: the exact mode DP (:mod:`pzc.solvers.enumerate_modes`) on the nominal
:class:`ModeTask` re-targeted with :func:`dataclasses.replace` (:func:`retarget`):
``c0`` = c(k-1), ``initial_mode`` = the mode applied at k-1, ``steps`` = N - k, each
load's ``x0`` = its measured state, ``charge_limit`` less the closings already used.
The final boxes, modes, graph and objective are the nominal task's; nothing goes back
to the text. The DP is exact (it proves each re-plan optimal): on
examples/receding_recovery.pzs it solves the nominal 20-step task in ~0.05 s where
HiGHS on the lowered mode MILP takes ~0.9 s, and a re-solve takes ~20 ms against
~110 ms when rebuilt from text (``benchmarks/receding_reuse.py --case modes``,
docs/receding.md).

Ties: objectives such as least energy have many optimal sequences. When the previous
plan's tail is still feasible from the measured state and as good as the re-optimised
one, it is kept (re-planning among equals would switch for nothing); without a
disturbance the closed loop therefore applies the open-loop sequence.

Fallback: when the remaining problem has no solution, the minimum final error, as for
fixed levels (:mod:`pzc.analysis.receding`), lexicographically: (1) the violation of
the first final line over its tolerance, t_0 / tol_0 (the position), (2) at that, the
violation of the other lines over their tolerances, (3) at that, the task's objective.
With the DP each stage is a search for the least widening of the boxes that still has
a solution: the DP decides "some sequence ends within tol_i + tau·tol_i" exactly (a
zero tolerance counts in SI units, as the fixed-level weights), and tau is bisected to
FALLBACK_PRECISION. Stage (2) widens the other lines together, so
with more than one of them (two actuators) it minimises their largest normalised
violation rather than their sum; with one (theta, omega of one actuator) the two agree.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Optional, Sequence

import numpy as np
import scipy.linalg

from pzc.analysis.receding import (Disturbance, Loop, RecedingInfeasible, RecedingResult,
                                   StepSolve, task_notes)
from pzc.analysis.simulate import BOX_SLACK
from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.solvers.enumerate import final_tolerance
from pzc.solvers.enumerate_modes import SOLVER_NAME, solve_modes
from pzc.task.from_levels import is_level_task
from pzc.task.switched import ModeTask
from pzc.ir import Status

#: the fallback's widening tau is bisected until its bracket is this narrow (in
#: tolerances of the line, relative to tau when tau > 1)
FALLBACK_PRECISION = 1e-4


# --------------------------------------------------------------------------- plant
@dataclass(frozen=True)
class Mechanics:
    """The actuators of a mode task as one plant: block-diagonal A and S, B per load
    (column j feeds load j's node voltage), states and signals concatenated."""

    A: np.ndarray  # (n, n)
    B: np.ndarray  # (n, L)
    S: np.ndarray  # (m, n)
    x0: np.ndarray  # (n,)
    states: tuple  # slice of the state vector per load
    signal_names: tuple
    signal_units: tuple
    nodes: np.ndarray  # (L,) node index feeding each load
    Ts: float

    @property
    def order(self) -> int:
        return self.A.shape[0]


def mechanics(task: ModeTask) -> Mechanics:
    """Signals keep their names for one actuator and become ``load.signal`` for more."""
    loads = task.loads
    A = scipy.linalg.block_diag(*[ld.plant.A for ld in loads])
    S = scipy.linalg.block_diag(*[ld.plant.S for ld in loads])
    B = np.zeros((A.shape[0], len(loads)))
    states, names, units, at = [], [], [], 0
    for j, ld in enumerate(loads):
        n = ld.plant.A.shape[0]
        B[at:at + n, j] = ld.plant.B
        states.append(slice(at, at + n))
        at += n
        prefix = f"{ld.name}." if len(loads) > 1 else ""
        names += [prefix + s for s in ld.plant.signal_names]
        units += list(ld.plant.signal_units)
    x0 = np.concatenate([ld.x0 for ld in loads]).astype(float)
    return Mechanics(A, B, S, x0, tuple(states), tuple(names), tuple(units),
                     np.array([ld.node for ld in loads], int), task.Ts)


def final_rows(task: ModeTask, mech: Mechanics) -> list[tuple[int, object]]:
    """(signal index in the combined plant, FinalRow) per final line, loads in order."""
    out, at = [], 0
    for ld in task.loads:
        out += [(at + row.signal, row) for row in ld.final]
        at += len(ld.plant.signal_names)
    return out


def circuit_run(task: ModeTask, modes: Sequence[int]) -> np.ndarray:
    """c(-1..N-1): the start state and the state after each mode (N+1 rows)."""
    c0 = task.c0.astype(float).reshape(1, task.n_nodes)
    return np.vstack([c0, task.run(modes)]) if len(modes) else c0


def plant_run(mech: Mechanics, c: np.ndarray, dist: Disturbance, noise: np.ndarray) -> np.ndarray:
    """Mechanical states x(0..N) under node voltages c(0..N-1) (rows), disturbed."""
    xs = np.empty((len(c) + 1, mech.order))
    xs[0] = mech.x0
    for k, ck in enumerate(c):
        xs[k + 1] = mech.A @ xs[k] + mech.B @ (ck[mech.nodes] + dist.offset_V) + noise[k]
    return xs


# --------------------------------------------------------------------------- re-targeting
def retarget(task: ModeTask, past: Sequence[int], c_prev: np.ndarray,
             x_meas: np.ndarray, mech: Mechanics) -> ModeTask:
    """The remaining problem at step k = len(past): same circuit, boxes and objective,
    started from c(k-1), the last applied mode and the measured mechanical state."""
    if not len(past):
        return replace(task, loads=tuple(replace(ld, x0=x_meas[s].copy())
                                         for ld, s in zip(task.loads, mech.states)))
    limit = task.charge_limit
    if limit is not None:
        limit -= task.sequence_cost(past)["charges"]
    loads = tuple(replace(ld, x0=x_meas[s].copy()) for ld, s in zip(task.loads, mech.states))
    return replace(task, c0=np.asarray(c_prev, float).copy(),
                   initial_mode=task.mode_names[int(past[-1])], steps=task.steps - len(past),
                   loads=loads, charge_limit=limit)


def final_signals(task: ModeTask, modes: Sequence[int]) -> np.ndarray:
    return task.final_signals(modes)


def _rows(task: ModeTask) -> list:
    return [row for ld in task.loads for row in ld.final]


def violations(task: ModeTask, modes: Sequence[int]) -> np.ndarray:
    """t_i = distance of final line i outside its box (physical units, >= 0)."""
    s, rows = final_signals(task, modes), _rows(task)
    return np.array([max(0.0, abs(v - r.target) - r.tolerance) for v, r in zip(s, rows)])


def objective_value(task: ModeTask, modes: Sequence[int]) -> float:
    return task.objective_value(modes)


def _still_good(sub: ModeTask, tail: np.ndarray, best: float) -> bool:
    """Is the old plan's tail legal, inside the boxes (the DP's acceptance rule) and as
    good as the re-optimised value ``best`` (relative 1e-9, as the certificate)?"""
    if len(tail) != sub.steps or not sub.legal(tail):
        return False
    if sub.charge_limit is not None and sub.sequence_cost(tail)["charges"] > sub.charge_limit:
        return False
    rows = _rows(sub)
    lo, hi = np.array([r.lo for r in rows]), np.array([r.hi for r in rows])
    s, tol = final_signals(sub, tail), final_tolerance(lo, hi, np.ones_like(lo))
    if np.any((s < lo - tol) | (s > hi + tol)):
        return False
    v = objective_value(sub, tail)
    gap = (best - v) if sub.sense == "maximize" else (v - best)
    return gap <= 1e-9 * max(abs(best), abs(v)) + 1e-15


# --------------------------------------------------------------------------- fallback
def _units(task: ModeTask) -> np.ndarray:
    """The unit a violation is counted in per final line: its tolerance, or 1 (SI) for
    a zero tolerance (the weights of the fixed-level fallback)."""
    return np.array([r.tolerance if r.tolerance > 0 else 1.0 for r in _rows(task)])


def _widened(task: ModeTask, tau: dict) -> ModeTask:
    """Only the final lines in ``tau`` (flat index -> widening in units of
    :func:`_units`, >= 0), their tolerances grown by it; the others are dropped."""
    units, loads, at = _units(task), [], 0
    for ld in task.loads:
        rows = tuple(replace(r, tolerance=r.tolerance + tau[at + i] * units[at + i])
                     for i, r in enumerate(ld.final) if at + i in tau)
        at += len(ld.final)
        loads.append(replace(ld, final=rows))
    return replace(task, loads=tuple(loads))


def _least_widening(task: ModeTask, fixed: dict, free: list[int], seq: np.ndarray,
                    options: SolveOptions) -> tuple[float, np.ndarray, int]:
    """Smallest tau >= 0 such that some sequence ends within tol_i + tau·unit_i on the
    lines ``free`` (and the widened lines ``fixed``), by bisection with the exact DP
    as the oracle; ``seq`` is a sequence meeting ``fixed`` (it gives the first upper
    end). Returns (tau, a sequence achieving it, DP calls)."""
    units = _units(task)[free]

    def tau_of(s):
        return float(np.max(violations(task, s)[free] / units))

    def probe(tau):
        sol = solve_modes(_widened(task, {**fixed, **{i: tau for i in free}}), options,
                          feasible_only=True)
        return sol.levels if sol.status == Status.FEASIBLE else None

    lo, hi, best, calls = 0.0, tau_of(seq), np.asarray(seq, int), 1
    s = probe(0.0)
    if s is not None:
        return 0.0, np.asarray(s, int), calls
    while hi - lo > FALLBACK_PRECISION * max(1.0, hi):
        mid = 0.5 * (lo + hi)
        s = probe(mid)
        calls += 1
        if s is None:
            lo = mid
        else:
            best, hi = np.asarray(s, int), min(mid, tau_of(s))
    return max(hi, tau_of(best)), best, calls


def min_error_tail(sub: ModeTask, plan_tail: np.ndarray, options: SolveOptions = SolveOptions()):
    """The lexicographic minimum-final-error sequence of the remaining problem ``sub``
    (module docstring); ``plan_tail`` is any legal sequence for it (the previous plan).
    Returns (tail, violations per final line in physical units, DP calls)."""
    n = len(_rows(sub))
    tau0, seq, calls = _least_widening(sub, {}, [0], plan_tail, options)
    fixed = {0: tau0 * (1 + 1e-9) + 1e-12}  # the stage's value, capped for the next
    others = list(range(1, n))
    if others:
        tau1, seq, c2 = _least_widening(sub, fixed, others, seq, options)
        calls += c2
        fixed.update({i: tau1 * (1 + 1e-9) + 1e-12 for i in others})
    sol = solve_modes(_widened(sub, fixed), options)  # (3) the objective at those errors
    calls += 1
    if sol.status.has_solution and sol.levels is not None:
        seq = np.asarray(sol.levels, int)
    return seq, violations(sub, seq), calls


# --------------------------------------------------------------------------- solves
class ModeStepSolver:
    """Re-solves of one compiled Case-2 task by the exact mode DP on the re-targeted
    ModeTask. :meth:`solve` returns the full mode sequence (past as given)."""

    backend = SOLVER_NAME

    def __init__(self, compiled, options: SolveOptions = SolveOptions()):
        if is_level_task(compiled.switched):
            raise ValueError("ModeStepSolver needs a task on a circuit with nodes and modes")
        self.task: ModeTask = compiled.discrete
        self.mech = mechanics(self.task)
        self.options = options

    def remaining(self, past: Sequence[int], c_prev: np.ndarray, x_meas: np.ndarray) -> ModeTask:
        """The remaining problem at step len(past) (:func:`retarget`)."""
        return retarget(self.task, past, c_prev, x_meas, self.mech)

    def solve(self, past: Sequence[int], c_prev: np.ndarray, x_meas: np.ndarray,
              plan: Optional[np.ndarray]):
        """(modes, status, fallback, objective, reason, solve_s) at step len(past)."""
        t0, k = time.perf_counter(), len(past)
        sub = self.remaining(past, c_prev, x_meas)
        prefix = np.asarray(past, int)
        try:
            sol = solve_modes(sub, self.options)
        except BackendRefused as exc:  # budget: keep the plan, say so
            if plan is None:
                raise
            return plan, "refused", False, None, str(exc), time.perf_counter() - t0
        if sol.status.has_solution and sol.levels is not None:
            tail, status = np.asarray(sol.levels, int), sol.status.value
            if plan is not None and _still_good(sub, plan[k:], float(sol.objective)):
                tail, status = plan[k:], "optimal, plan kept"
            full = np.concatenate([prefix, tail])
            return (full, status, False, objective_value(self.task, full), "",
                    time.perf_counter() - t0)
        if plan is None:
            raise RecedingInfeasible(sol.message or "the nominal task is infeasible")
        reason = sol.message or f"re-optimisation {sol.status.value}"
        try:
            tail, _, _ = min_error_tail(sub, plan[k:], self.options)
        except BackendRefused as exc:  # the fallback's DP ran out of budget: keep the plan
            why = f"{reason}; the minimum-error search stopped ({exc}), the previous plan was kept"
            return plan, "refused", True, None, why, time.perf_counter() - t0
        return (np.concatenate([prefix, tail]), "fallback", True, None, reason,
                time.perf_counter() - t0)


# --------------------------------------------------------------------------- loop
@dataclass(frozen=True)
class ModeRecedingResult(RecedingResult):
    """:class:`RecedingResult` plus the circuit: node voltages c(-1..N-1) per loop."""

    node_names: tuple = ()
    open_nodes: Optional[np.ndarray] = None  # (N+1, n_c)
    closed_nodes: Optional[np.ndarray] = None
    objective: str = ""

    resolved_on = "the re-targeted mode task (exact DP)"

    def loop_notes(self, lp: Loop) -> list[str]:
        """The text report's extra line per loop: where the circuit ends."""
        c = (self.open_nodes if lp.name == "open" else self.closed_nodes)[-1]
        nodes = ", ".join(f"{n} = {v:.6g} V" for n, v in zip(self.node_names, c))
        kept = "" if lp.name == "open" else \
            f"; plan kept (tie) at {sum(s.status.endswith('plan kept') for s in self.solves)} step(s)"
        return [f"    circuit at the end: {nodes} ({self.objective}){kept}"]

    def to_dict(self) -> dict:
        d = super().to_dict()
        d["circuit"] = {"nodes": list(self.node_names), "objective": self.objective,
                        "open": self.open_nodes.tolist(), "closed": self.closed_nodes.tolist(),
                        "open_final": dict(zip(self.node_names, self.open_nodes[-1].tolist())),
                        "closed_final": dict(zip(self.node_names, self.closed_nodes[-1].tolist()))}
        d["resolver"] = "exact mode DP on the re-targeted ModeTask"
        return d


def _loop(name: str, task: ModeTask, mech: Mechanics, modes: np.ndarray,
          xs: np.ndarray, c: np.ndarray) -> Loop:
    sig = xs @ mech.S.T
    final = {mech.signal_names[i]: float(sig[-1, i]) for i in range(len(mech.signal_names))}
    inside = {}
    for idx, row in final_rows(task, mech):
        slack = BOX_SLACK * row.tolerance
        inside[mech.signal_names[idx]] = bool(row.lo - slack <= sig[-1, idx] <= row.hi + slack)
    cost = task.sequence_cost(modes)
    u = c[1:, mech.nodes[0]]  # the first actuator's commanded voltage (without offset)
    return Loop(name, np.asarray(modes, int), u, xs, sig, final, inside,
                float(cost["energy_J"]), int(cost["charges"]), int(cost["switches"]))


def run_receding_modes(compiled, disturbance: Disturbance = Disturbance(),
                       options: SolveOptions = SolveOptions(),
                       solver: Optional[ModeStepSolver] = None, on_step=None) -> ModeRecedingResult:
    """Open loop vs shrinking-horizon closed loop on the disturbed mechanics of a
    Case-2 task (``on_step(k, N)`` after each re-solve)."""
    t_start = time.perf_counter()
    solver = solver or ModeStepSolver(compiled, options)
    task, mech = solver.task, solver.mech
    N = task.steps
    noise = disturbance.noise(N, mech.order)
    past: list[int] = []
    solves: list[StepSolve] = []
    c_prev, x_meas, plan, open_modes = task.c0.astype(float), mech.x0.copy(), None, None
    for k in range(N):
        modes, status, fb, obj, reason, dt = solver.solve(past, c_prev, x_meas, plan)
        if k == 0:
            open_modes = modes.copy()
        plan, mk = modes, int(modes[k])
        solves.append(StepSolve(k, status, fb, dt, obj, mk, reason))
        past.append(mk)
        c_prev = task.modes[mk].apply(c_prev)
        x_meas = mech.A @ x_meas + mech.B @ (c_prev[mech.nodes] + disturbance.offset_V) + noise[k]
        if on_step is not None:
            on_step(k + 1, N)
    closed_modes = np.array(past, int)
    c_open, c_closed = circuit_run(task, open_modes), circuit_run(task, closed_modes)
    open_loop = _loop("open", task, mech, open_modes,
                      plant_run(mech, c_open[1:], disturbance, noise), c_open)
    closed = _loop("closed", task, mech, closed_modes,
                   plant_run(mech, c_closed[1:], disturbance, noise), c_closed)
    nominal = plant_run(mech, c_open[1:], Disturbance(), np.zeros((N, mech.order))) @ mech.S.T
    names = mech.signal_names
    return ModeRecedingResult(
        task=task.name, backend=solver.backend, steps=N, sample_s=task.Ts,
        disturbance=disturbance, levels=task.mode_names, signal_names=names,
        signal_units=mech.signal_units,
        boxes={names[i]: (r.lo, r.hi) for i, r in final_rows(task, mech)},
        open=open_loop, closed=closed,
        nominal_final={names[i]: float(nominal[-1, i]) for i in range(len(names))},
        solves=tuple(solves), total_s=time.perf_counter() - t_start, notes=task_notes(compiled),
        node_names=task.node_names, open_nodes=c_open, closed_nodes=c_closed,
        objective=f"{task.sense} {task.objective}"
        + (f" {task.node_names[task.objective_node]}" if task.objective == "final" else ""))

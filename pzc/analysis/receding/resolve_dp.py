"""Receding-horizon re-solves on the re-targeted task (the exact DP; thesis 3.3.5).

The remaining problem at step k is the nominal :class:`SwitchedTask` re-targeted with
:func:`dataclasses.replace` (:func:`retarget`): ``c0`` = c(k-1), ``initial_mode`` =
the mode applied at k-1, ``steps`` = N - k, each actuator's ``x0`` = its measured
state, ``charge_limit`` less the closings already used. The final boxes, modes, graph
and objective are the nominal task's; nothing goes back to the text. The exact mode DP
(:mod:`pzc.solvers.dp_circuit`) solves it and proves each re-plan optimal: on
examples/receding_recovery.pzs it solves the nominal 20-step task in ~0.05 s where
HiGHS on the lowered mode MILP takes ~0.9 s, and a re-solve takes ~20 ms against
~110 ms when rebuilt from text (``benchmarks/receding_reuse.py --case modes``,
docs/receding.md).

Ties: objectives such as least energy have many optimal sequences. When the previous
plan's tail is still feasible from the measured state and as good as the re-optimised
one, it is kept (re-planning among equals would switch for nothing); without a
disturbance the closed loop therefore applies the open-loop sequence.

Fallback: when the remaining problem has no solution, the minimum final error, as the
row-shift solver does (:mod:`pzc.analysis.receding.resolve_ir`), lexicographically:
(1) the violation of the first final line over its tolerance, t_0 / tol_0 (the
position), (2) at that, the violation of the other lines over their tolerances, (3) at
that, the task's objective. With the DP each stage is a search for the least widening
of the boxes that still has a solution: the DP decides "some sequence ends within
tol_i + tau·tol_i" exactly (a zero tolerance counts in SI units, as the row-shift
weights), and tau is bisected to FALLBACK_PRECISION. Stage (2) widens the other lines
together, so with more than one of them (two actuators) it minimises their largest
normalised violation rather than their sum; with one (theta, omega of one actuator)
the two agree.
"""
from __future__ import annotations

import time
from dataclasses import replace
from typing import Optional, Sequence

import numpy as np

from pzc.analysis.receding.loop import RecedingInfeasible
from pzc.ir import Status
from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.solvers.exact import final_tolerance
from pzc.solvers.dp_circuit import SOLVER_NAME, solve_circuit
from pzc.task.switched import SwitchedTask

#: the fallback's widening tau is bisected until its bracket is this narrow (in
#: tolerances of the line, relative to tau when tau > 1)
FALLBACK_PRECISION = 1e-4


# --------------------------------------------------------------------------- re-targeting
def retarget(task: SwitchedTask, past: Sequence[int], c_prev: np.ndarray,
             x_meas: np.ndarray) -> SwitchedTask:
    """The remaining problem at step k = len(past): same circuit, boxes and objective,
    started from c(k-1), the last applied mode and the measured mechanical state
    ``x_meas`` (the actuators' states concatenated, :func:`~pzc.analysis.receding.loop.
    mechanics`; robust scenario loads keep theirs)."""
    loads, at = [], 0
    for ld in task.loads:
        if not ld.scenario:
            n = ld.plant.order
            ld, at = replace(ld, x0=np.asarray(x_meas[at:at + n], float).copy()), at + n
        loads.append(ld)
    if not len(past):
        return replace(task, loads=tuple(loads))
    limit = task.charge_limit
    if limit is not None:
        limit -= task.sequence_cost(past)["charges"]
    return replace(task, c0=np.asarray(c_prev, float).copy(),
                   initial_mode=task.mode_names[int(past[-1])], steps=task.steps - len(past),
                   loads=tuple(loads), charge_limit=limit)


def _rows(task: SwitchedTask) -> list:
    return [row for ld in task.loads for row in ld.final]


def violations(task: SwitchedTask, modes: Sequence[int]) -> np.ndarray:
    """t_i = distance of final line i outside its box (physical units, >= 0)."""
    s, rows = task.final_signals(modes), _rows(task)
    return np.array([max(0.0, abs(v - r.target) - r.tolerance) for v, r in zip(s, rows)])


def _still_good(sub: SwitchedTask, tail: np.ndarray, best: float) -> bool:
    """Is the old plan's tail legal, inside the boxes (the DP's acceptance rule) and as
    good as the re-optimised value ``best`` (relative 1e-9, as the certificate)?"""
    if len(tail) != sub.steps or not sub.legal(tail):
        return False
    if sub.charge_limit is not None and sub.sequence_cost(tail)["charges"] > sub.charge_limit:
        return False
    rows = _rows(sub)
    lo, hi = np.array([r.lo for r in rows]), np.array([r.hi for r in rows])
    s, tol = sub.final_signals(tail), final_tolerance(lo, hi, np.ones_like(lo))
    if np.any((s < lo - tol) | (s > hi + tol)):
        return False
    v = sub.objective_value(tail)
    gap = (best - v) if sub.sense == "maximize" else (v - best)
    return gap <= 1e-9 * max(abs(best), abs(v)) + 1e-15


# --------------------------------------------------------------------------- fallback
def _units(task: SwitchedTask) -> np.ndarray:
    """The unit a violation is counted in per final line: its tolerance, or 1 (SI) for
    a zero tolerance (the weights of the fixed-level fallback)."""
    return np.array([r.tolerance if r.tolerance > 0 else 1.0 for r in _rows(task)])


def _widened(task: SwitchedTask, tau: dict) -> SwitchedTask:
    """Only the final lines in ``tau`` (flat index -> widening in units of
    :func:`_units`, >= 0), their tolerances grown by it; the others are dropped."""
    units, loads, at = _units(task), [], 0
    for ld in task.loads:
        rows = tuple(replace(r, tolerance=r.tolerance + tau[at + i] * units[at + i])
                     for i, r in enumerate(ld.final) if at + i in tau)
        at += len(ld.final)
        loads.append(replace(ld, final=rows))
    return replace(task, loads=tuple(loads))


def _least_widening(task: SwitchedTask, fixed: dict, free: list[int], seq: np.ndarray,
                    options: SolveOptions) -> tuple[float, np.ndarray, int]:
    """Smallest tau >= 0 such that some sequence ends within tol_i + tau·unit_i on the
    lines ``free`` (and the widened lines ``fixed``), by bisection with the exact DP
    as the oracle; ``seq`` is a sequence meeting ``fixed`` (it gives the first upper
    end). Returns (tau, a sequence achieving it, DP calls)."""
    units = _units(task)[free]

    def tau_of(s):
        return float(np.max(violations(task, s)[free] / units))

    def probe(tau):
        sol = solve_circuit(_widened(task, {**fixed, **{i: tau for i in free}}), options,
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


def min_error_tail(sub: SwitchedTask, plan_tail: np.ndarray, options: SolveOptions = SolveOptions()):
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
    sol = solve_circuit(_widened(sub, fixed), options)  # (3) the objective at those errors
    calls += 1
    if sol.status.has_solution and sol.levels is not None:
        seq = np.asarray(sol.levels, int)
    return seq, violations(sub, seq), calls


# --------------------------------------------------------------------------- solves
class RetargetSolver:
    """Re-solves of one compiled task by the exact mode DP on the re-targeted task.
    :meth:`solve` returns the full mode sequence (past as given)."""

    backend = SOLVER_NAME
    resolved_on = "the re-targeted mode task (exact DP)"
    resolver = "exact mode DP on the re-targeted SwitchedTask"

    def __init__(self, compiled, options: SolveOptions = SolveOptions()):
        self.task = compiled.switched
        if self.task.is_finite_state:
            raise ValueError("the exact mode DP re-solves tasks on a circuit with nodes and "
                             "modes; a level circuit re-solves by row shifts of its MILP")
        self.options = options

    def remaining(self, past: Sequence[int], c_prev: np.ndarray, x_meas: np.ndarray) -> SwitchedTask:
        """The remaining problem at step len(past) (:func:`retarget`)."""
        return retarget(self.task, past, c_prev, x_meas)

    def solve(self, past: Sequence[int], c_prev: np.ndarray, x_meas: np.ndarray,
              plan: Optional[np.ndarray]):
        """(modes, status, fallback, objective, reason, solve_s) at step len(past);
        without a ``plan`` (step 0) an infeasible task raises :class:`RecedingInfeasible`."""
        t0, k = time.perf_counter(), len(past)
        sub = self.remaining(past, c_prev, x_meas)
        prefix = np.asarray(past, int)
        try:
            sol = solve_circuit(sub, self.options)
        except BackendRefused as exc:  # budget: keep the plan, say so
            if plan is None:
                raise
            return plan, "refused", False, None, str(exc), time.perf_counter() - t0
        if sol.status.has_solution and sol.levels is not None:
            tail, status = np.asarray(sol.levels, int), sol.status.value
            if plan is not None and _still_good(sub, plan[k:], float(sol.objective)):
                tail, status = plan[k:], "optimal, plan kept"
            full = np.concatenate([prefix, tail])
            return (full, status, False, self.task.objective_value(full), "",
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

"""Policy for running a second, exact solver above the back ends (no back end runs
another one).

This module holds the *reference gap* of a heuristic's answer (the osqp penalty method):
how far its objective is from the exact optimum. The certificate half (the exact DP
that proves a MILP's answer on a circuit with modes) is written by the pipeline's owner
beside it.
"""
from __future__ import annotations

import time

from pzc.ir import Solution, Status
from pzc.solvers.base import BackendRefused, SolveOptions, modules_available

#: info["reference"] when the exact reference solve is switched off (--no-reference)
REFERENCE_OFF = "off"
#: finite-state tasks: the meet-in-the-middle search gives the reference up to this many
#: half paths; beyond it direct HiGHS on the IR does (REFERENCE_HIGHS_S at most)
REFERENCE_MAX_HALF_PATHS = 2**16
REFERENCE_HIGHS_S = 5.0
#: circuits with a continuous state: seconds the exact mode DP may take for the reference
REFERENCE_BUDGET_S = 5.0


def reference_gap(task, lowered, solution: Solution, options: SolveOptions) -> dict:
    """The entries a heuristic's FEASIBLE answer adds to its ``info`` (nothing for any
    other status): ``reference`` (the exact solver used, why none was, or "off" when
    ``options.reference`` is False), ``reference_objective``, ``gap`` = (objective -
    optimum) / |optimum| when minimising, (optimum - objective) / |optimum| when
    maximising (>= 0, 0 at the optimum), and ``reference_s``, the time of that solve
    (outside the heuristic's ``solve_s``). ``lowered`` is the task's lowering (or None);
    its IR is the fallback reference of a finite-state task."""
    from pzc.task.plant import DiscreteTask

    if solution.status != Status.FEASIBLE:
        return {}
    if not options.reference:
        return {"reference": REFERENCE_OFF}
    if isinstance(task, DiscreteTask):  # bridge: goes with DiscreteTask (then: task.is_finite_state)
        return _finite_state_gap(task, lowered.ir if lowered is not None else None, solution.objective)
    return _circuit_gap(task, solution.objective, options)


def _finite_state_gap(task, ir, objective: float) -> dict:
    """Against the meet-in-the-middle search when its half-path count is small, else
    direct HiGHS on the IR."""
    from pzc.solvers.enumerate import EnumerateBackend

    t0 = time.perf_counter()
    ref, name = None, None
    try:
        ref = EnumerateBackend(max_half_paths=REFERENCE_MAX_HALF_PATHS).solve(None, task, SolveOptions())
        name = "enumerate"
    except BackendRefused:
        if ir is not None and modules_available(("highspy",)):
            ref, name = _highs_optimum(ir, task), "highs"
    out = {"reference_s": time.perf_counter() - t0}
    if ref is None:
        out["reference"] = "none: enumeration too large and no IR/HiGHS to compare with"
    elif ref.status != Status.OPTIMAL or ref.objective is None:
        out["reference"] = f"{name}: {ref.status.value}, no gap computed"
    else:
        out["reference"] = name
        out["reference_objective"] = float(ref.objective)
        out["gap"] = float((objective - ref.objective) / max(abs(ref.objective), 1e-300))
    return out


def _highs_optimum(ir, task) -> Solution:
    """HiGHS on the IR, its objective back in physical units when optimal."""
    from pzc.lower.passes.scaling import unscale_objective
    from pzc.solvers.highs import HighsBackend

    sol = HighsBackend().solve(ir, task, SolveOptions(time_limit=REFERENCE_HIGHS_S))
    if sol.status == Status.OPTIMAL:
        sol.objective = unscale_objective(ir.scaling, sol.objective)
    return sol


def _circuit_gap(task, objective: float, options: SolveOptions) -> dict:
    """Against the exact mode DP, when it answers within REFERENCE_BUDGET_S (or the
    user's smaller time limit)."""
    from pzc.solvers.dp_circuit import SOLVER_NAME, solve_circuit

    t0 = time.perf_counter()
    budget = REFERENCE_BUDGET_S if options.time_limit is None else min(REFERENCE_BUDGET_S,
                                                                        options.time_limit)
    try:
        ref = solve_circuit(task, SolveOptions(time_limit=budget))
    except BackendRefused as exc:
        return {"reference": f"none: {str(exc).split(';')[0]}",
                "reference_s": time.perf_counter() - t0}
    out: dict = {"reference_s": time.perf_counter() - t0}
    if ref.status != Status.OPTIMAL or ref.objective is None:
        out["reference"] = f"{SOLVER_NAME}: {ref.status.value}, no gap computed"
        return out
    sign = -1.0 if task.sense == "maximize" else 1.0
    out.update(reference=SOLVER_NAME, reference_objective=float(ref.objective),
               gap=float(sign * (objective - ref.objective) / max(abs(ref.objective), 1e-300)))
    return out


def wants_reference(backend) -> bool:
    """A back end whose answers are relaxations rounded (a heuristic) gets a reference gap."""
    return "relaxation" in getattr(backend, "capabilities", ())


__all__ = ["REFERENCE_OFF", "reference_gap", "wants_reference"]

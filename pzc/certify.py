"""The one place that runs a second, exact solver beside the back end the user chose.

Certificate (``pzc.pipeline.solve`` on circuit tasks): the exact circuit DP
(``enumerate``) runs first when a MILP back end is asked for. If it proves the optimum
within its budget, the result says so (``certificate.proved_by``), the MILP still runs
and is reported beside it, and when the MILP did not reach the certified value the
DP's sequence is the answer.

The budget that decides whether the DP certifies is a count of expanded states
(``CERTIFICATE_MAX_EXPANDED``), so the answer does not depend on the machine or its
load; wall clocks (the user's --time-limit, else ``SAFETY_TIME_LIMIT_S``) are only a
safety net, and the certificate says when one cut a search short.

Reference gap (``pzc.pipeline.solve`` for heuristic back ends, the osqp penalty method):
how far a heuristic's objective is from the exact optimum, :func:`reference_gap`.

Nothing here chooses the user's back end or decodes its answer: the pipeline does
that, and hands this module the task, the options and the Solutions.
"""
from __future__ import annotations

import time
from dataclasses import replace
from typing import Optional

from pzc.ir import Solution, Status
from pzc.solvers import BackendRefused, SolveOptions
from pzc.solvers.base import modules_available
from pzc.task.from_levels import is_level_task
from pzc.task.switched import SwitchedTask

# ---------------------------------------------------------------- certificate (pipeline)

#: children the certificate's exact DP may generate before the MILP alone decides. A
#: count, so the same task is certified (or not) on every machine and under any load.
#: Calibrated on the examples: the largest one, two_actuators.pzs hot_start, is certified
#: after 1.18 M expanded states (docs/performance.md); 4 M leave a margin of 3.4.
CERTIFICATE_MAX_EXPANDED = 4_000_000
#: wall-clock safety net of every search here when the user gave no --time-limit; on a
#: working machine the budgets above end a search first. When it does cut a search
#: short the result says so ("cut short by the safety time limit").
SAFETY_TIME_LIMIT_S = 600.0
#: once the exact DP has proved the optimum (or infeasibility) the MILP only cross-checks
#: it: unless the user gave a time limit, it gets this many seconds (the DP closes the
#: 3.3.4 gap far sooner than HiGHS, docs/performance.md). It never changes the answer,
#: only whether ``proved_by`` names the MILP too.
CERTIFIED_MILP_LIMIT_S = 2.0
#: a MILP and the exact DP agree within this relative tolerance, or this tolerance
#: times the objective's scale (C·Vs², Vs or 1: exact.objective_scale), HiGHS's
#: primal feasibility tolerance on the scaled model: an optimum of 0 V proved as
#: 8.7e-14 V is the same optimum, 400 nJ and 800 nJ are not
AGREE_REL_TOL = 1e-6
AGREE_ABS_TOL = 1e-7


def wanted(task: SwitchedTask) -> bool:
    """Is this task's answer certified by the exact circuit DP? Every task on a mode
    circuit, none on a level circuit.

    Why: a mode circuit's MILP carries the products w·c (eq 3.19, hull or big-M rows),
    whose relaxation is weak; the circuit DP proves those optima 30-190 times faster
    than the fastest MILP formulation (docs/performance.md, "The DP is the
    certificate"), so it is run first and cross-checks the MILP. A level circuit's MILP
    has no products and the MILP back ends prove it themselves; its exact search (meet
    in the middle) grows as 2^(N/2) and is no cheap second opinion, so the chosen back
    end answers alone there (and a Solution then has no ``certificate``)."""
    return not is_level_task(task)


def clock(options: SolveOptions) -> tuple[float, str]:
    """(wall-clock limit of a search, how to name it when it cuts the search short)."""
    if options.time_limit is not None:
        return options.time_limit, f"--time-limit {options.time_limit:g} s"
    return SAFETY_TIME_LIMIT_S, (f"the safety time limit ({SAFETY_TIME_LIMIT_S:g} s; "
                                 "no --time-limit given)")


def exact(task: SwitchedTask, options: SolveOptions, max_expanded: int):
    """(Solution, None) of the exact DP within ``max_expanded`` children and the clock
    of :func:`clock`, or (None, the SearchCutShort / refusal that stopped it)."""
    from pzc.solvers.dp_circuit import solve_circuit

    limit, _ = clock(options)
    try:
        return solve_circuit(task, replace(options, time_limit=limit), max_expanded=max_expanded), None
    except BackendRefused as exc:
        return None, exc


def why_stopped(exc: BackendRefused, options: SolveOptions) -> str:
    """The DP's refusal, saying whether a deterministic budget or a clock ended it."""
    if getattr(exc, "by_clock", False):
        return f"search cut short by {clock(options)[1]}: {exc}"
    return str(exc)


def before_milp(task: SwitchedTask, options: SolveOptions) -> tuple[Optional[Solution], str]:
    """(the DP's Solution or None, why it is None: "" when it ran): the certificate,
    run within CERTIFICATE_MAX_EXPANDED before the MILP (``--no-certify`` skips it)."""
    if not options.certify:
        return None, "switched off (--no-certify)"
    cert, stop = exact(task, options, CERTIFICATE_MAX_EXPANDED)
    if stop is not None:
        return None, why_stopped(stop, options) + "; the MILP alone answers"
    return cert, ""


def milp_limits(options: SolveOptions, cert: Optional[Solution]) -> tuple[SolveOptions, str]:
    """The MILP's options and what its time limit is: the user's, a short cross-check
    once the DP decided the task, or the safety net (it never runs without a limit)."""
    if options.time_limit is not None:
        return options, f"--time-limit {options.time_limit:g} s"
    if cert is not None and cert.status in (Status.OPTIMAL, Status.INFEASIBLE):
        what = "the optimum" if cert.status == Status.OPTIMAL else "infeasibility"
        return (replace(options, time_limit=CERTIFIED_MILP_LIMIT_S),
                f"cross-check limited to {CERTIFIED_MILP_LIMIT_S:g} s (the exact DP had proved {what})")
    return (replace(options, time_limit=SAFETY_TIME_LIMIT_S),
            f"the safety time limit ({SAFETY_TIME_LIMIT_S:g} s; no --time-limit given)")


def not_used(reason: str) -> dict:
    """A certificate entry for a solver that did not run, and why."""
    return {"status": "not used", "reason": reason}


def exact_info(cert: Solution) -> dict:
    """The certificate's ``exact`` entry of a DP that ran."""
    return {"solver": cert.solver, "status": cert.status.value, "objective": cert.objective,
            "solve_s": cert.solve_s, "nodes": cert.nodes}


def proved_by(sol: Solution) -> Optional[str]:
    """The solver of a Solution that proves something (an optimum or infeasibility)."""
    return sol.solver if sol.status in (Status.OPTIMAL, Status.INFEASIBLE) else None


def agrees(a: Optional[float], b: Optional[float], scale: float) -> bool:
    """Same optimum up to solver tolerances: relative, or absolute in units of the
    objective's scale (AGREE_REL_TOL, AGREE_ABS_TOL)."""
    if a is None or b is None:
        return False
    return abs(a - b) <= max(AGREE_REL_TOL * max(abs(a), abs(b)), AGREE_ABS_TOL * scale)


def combine(task: SwitchedTask, sol: Solution, modes, cert: Optional[Solution], why_not: str,
            milp_limit: str):
    """(Solution, mode sequence, certificate dict) of a MILP answer and the DP's
    certificate: pick the answer and say who proved what."""
    info = {"milp": {"solver": sol.solver, "status": sol.status.value, "objective": sol.objective,
                     "bound": sol.bound, "solve_s": sol.solve_s, "time_limit": milp_limit}}
    if sol.info.get("limit") is not None:
        info["milp"]["stopped_by"] = milp_limit if sol.info["limit"] == "time" else sol.message
    usable = cert is not None and cert.status in (Status.OPTIMAL, Status.INFEASIBLE)
    if not usable:
        info["proved_by"] = proved_by(sol)
        info["exact"] = exact_info(cert) if cert is not None else not_used(why_not or "not run")
        if sol.info.get("limit") == "time" and not sol.status.has_solution:
            sol = replace(sol, message=f"{sol.solver}: {sol.message} ({milp_limit}); "
                          f"exact DP: {why_not or cert.message}")
        return sol, modes, info
    info["exact"] = exact_info(cert)
    if cert.status == Status.INFEASIBLE:
        return _infeasible(sol, modes, cert, info)
    return _optimal(task, sol, modes, cert, info, milp_limit)


def _infeasible(sol: Solution, modes, cert: Solution, info: dict):
    """The DP proved infeasibility: the MILP agrees, or the two disagree (never hidden)."""
    info["proved_by"] = (f"{sol.solver} and {cert.solver}" if sol.status == Status.INFEASIBLE
                         else cert.solver)
    if sol.status.has_solution:
        info["disagreement"] = "the exact DP proves the task infeasible, the MILP found a solution"
        return replace(sol, status=Status.ERROR, message=info["disagreement"]), modes, info
    message = sol.message if sol.status == Status.INFEASIBLE else cert.message
    return replace(sol, status=Status.INFEASIBLE, message=message), None, info


def _optimal(task: SwitchedTask, sol: Solution, modes, cert: Solution, info: dict, milp_limit: str):
    """The DP proved the optimum: the MILP reached it, disagrees, or stopped short (then
    the DP's sequence is the answer)."""
    from pzc.solvers.exact import objective_scale

    milp_ok = sol.status.has_solution and agrees(sol.objective, cert.objective, objective_scale(task))
    proved = [s for s, ok in ((sol.solver, sol.status == Status.OPTIMAL), (cert.solver, True)) if ok]
    info["proved_by"] = " and ".join(proved)
    if sol.status == Status.OPTIMAL and not milp_ok:
        info["disagreement"] = (f"the MILP proved {sol.objective:.9g}, the exact DP "
                                f"{cert.objective:.9g}")
        return replace(sol, status=Status.ERROR, message=info["disagreement"]), modes, info
    if milp_ok:
        return replace(sol, status=Status.OPTIMAL), modes, info
    info["answer_from"] = cert.solver
    note = (f"{sol.solver} stopped at {sol.objective:.6g} (bound {sol.bound:.6g}; {milp_limit}); "
            if sol.objective is not None and sol.bound is not None else
            f"{sol.solver}: {sol.message or sol.status.value} ({milp_limit}); ")
    cert = replace(cert, message=note + f"the exact DP certified {cert.objective:.6g} in "
                   f"{cert.solve_s:.3g} s and its sequence is reported",
                   solve_s=sol.solve_s + cert.solve_s, build_s=sol.build_s)
    return cert, cert.levels, info


# ---------------------------------------------------------------- reference gap (heuristics)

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
    if solution.status != Status.FEASIBLE:
        return {}
    if not options.reference:
        return {"reference": REFERENCE_OFF}
    if is_level_task(task):  # the level circuit's exact search or its IR (eq 2.7)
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

"""The API's path for Case-2 circuits (mode automata with a continuous circuit state).

``pzc.api`` dispatches here when a task's circuit has nodes and modes. The steps are
the same as for fixed levels — build (ModeTask + lowering), solve, check, report — with
one addition: the exact mode DP (``enumerate``) runs first as a *certificate* when a
MILP back end is asked for. If it proves the optimum within its budget, the result
says so (``certificate.proved_by``), the MILP still runs and is reported beside it, and
when the MILP did not reach the certified value the DP's sequence is the answer.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Optional

from pzc.backends import BackendRefused, SolveOptions, get_backend
from pzc.compiler.passes.scaling import unscale_objective, unscale_x
from pzc.ir import Solution, Status

#: seconds the certificate may take before the MILP alone decides
CERTIFICATE_BUDGET_S = 5.0
#: once the exact DP has proved the optimum the MILP only cross-checks it: unless the
#: user gave a time limit, it gets this many seconds (HiGHS needs ~30-240 s to close the
#: 3.3.4 gap that the DP closes in 0.07 s)
CERTIFIED_MILP_LIMIT_S = 2.0
#: when no MILP can express the task (eq 3.12 on a dynamic circuit) the exact DP is
#: the only solver: it gets this long unless the user gave a time limit
ONLY_EXACT_BUDGET_S = 60.0


def lower_or_reason(task, options):
    """(Lowered, None) or (None, why the MILP back ends cannot take the task)."""
    from pzc.compiler.mode_lower import ModeLoweringOptions, NotLinearisable, lower_modes

    mode_options = ModeLoweringOptions(transitions=options.transitions or ModeLoweringOptions().transitions,
                                       products=options.products, scale=options.scale)
    try:
        return lower_modes(task, mode_options), None
    except NotLinearisable as exc:
        return None, str(exc)


def _certificate(task, options: SolveOptions, budget: float) -> tuple[Optional[Solution], str]:
    """The exact DP within ``budget`` seconds (never more than the user's time limit)."""
    from pzc.backends.enumerate_modes import solve_modes

    if options.time_limit is not None:
        budget = min(budget, options.time_limit)
    try:
        sol = solve_modes(task, replace(options, time_limit=budget))
    except BackendRefused as exc:
        return None, str(exc)
    return sol, ""


def solve(compiled, backend: str, options: SolveOptions):
    """(Solution, mode sequence or None, certificate dict or None)."""
    task, be = compiled.discrete, get_backend(backend)
    if backend == "enumerate":
        sol = be.solve(None, task, options)
        return sol, sol.levels, {"proved_by": sol.solver if sol.status == Status.OPTIMAL else None}
    if backend == "osqp":  # a heuristic: its own checked answer, never the DP's
        return _heuristic(compiled, be, options)
    if compiled.lowered is None:  # eq 3.12 on a dynamic circuit: only the exact DP applies
        cert, why_not = _certificate(task, options, ONLY_EXACT_BUDGET_S)
        if cert is None:
            raise BackendRefused(f"{compiled.lowering_note} The exact DP could not take it "
                                 f"either within {ONLY_EXACT_BUDGET_S:g} s: {why_not.split(';')[0]}."
                                 " Give it more time with --time-limit, shorten the horizon, or "
                                 "use `energy drawn` for a MILP")
        info = {"milp": f"not applicable: {compiled.lowering_note}", "proved_by": cert.solver,
                "answer_from": cert.solver}
        note = (f"{backend} cannot express this objective (eq 3.12 on a dynamic circuit is not "
                f"linear); the exact DP solved it")
        return replace(cert, message=note), cert.levels, info
    cert, why_not = (_certificate(task, options, CERTIFICATE_BUDGET_S) if options.certify
                     else (None, "switched off"))
    milp_options = options
    if cert is not None and cert.status == Status.OPTIMAL and options.time_limit is None:
        milp_options = replace(options, time_limit=CERTIFIED_MILP_LIMIT_S)
    sol = be.solve(compiled.lowered.ir, task, milp_options)
    scaling = compiled.lowered.ir.scaling
    modes = state = None
    if sol.x is not None and sol.status.has_solution:
        from pzc.compiler.mode_lower import decode_modes, decode_state

        x = unscale_x(scaling, sol.x)
        modes, state = decode_modes(compiled.lowered, x), decode_state(compiled.lowered, x)
    if sol.x is not None:
        sol = replace(sol, objective=unscale_objective(scaling, sol.objective),
                      bound=unscale_objective(scaling, sol.bound))
    sol.info["state"] = state
    return _combine(task, sol, modes, cert, why_not)


def _heuristic(compiled, be, options: SolveOptions):
    """The osqp penalty method on the mode IR (pzc.backends.osqp_modes): no certificate
    replaces its answer; the exact DP only gives its gap (``info["gap"]``). It refuses
    itself when there is no IR (eq 3.12 on a dynamic circuit)."""
    ir = compiled.lowered.ir if compiled.lowered is not None else None
    sol = be.solve(ir, compiled.discrete, options)
    modes = sol.levels if sol.status.has_solution else None
    return sol, modes, {"proved_by": None, "exact": "not used (a heuristic's answer; gap in solver info)"}


def _agrees(a: Optional[float], b: Optional[float]) -> bool:
    """Same optimum up to solver tolerances, relative: objectives are in J (~1e-7), V or
    counts, so an absolute tolerance would call 400 nJ and 800 nJ equal."""
    if a is None or b is None:
        return False
    return abs(a - b) <= 1e-6 * max(abs(a), abs(b)) + 1e-15


def _combine(task, sol: Solution, modes, cert: Optional[Solution], why_not: str):
    """Pick the answer and say who proved what."""
    info = {"milp": {"solver": sol.solver, "status": sol.status.value, "objective": sol.objective,
                     "bound": sol.bound, "solve_s": sol.solve_s}}
    if cert is None:
        info["proved_by"] = sol.solver if sol.status == Status.OPTIMAL else None
        info["exact"] = f"not used ({why_not})" if why_not else "not used"
        return sol, modes, info
    info["exact"] = {"solver": cert.solver, "status": cert.status.value,
                     "objective": cert.objective, "solve_s": cert.solve_s, "nodes": cert.nodes}
    if cert.status == Status.INFEASIBLE:
        info["proved_by"] = (f"{sol.solver} and {cert.solver}" if sol.status == Status.INFEASIBLE
                             else cert.solver)
        if sol.status.has_solution:  # the two disagree: report, never hide
            info["disagreement"] = "the exact DP proves the task infeasible, the MILP found a solution"
            return replace(sol, status=Status.ERROR, message=info["disagreement"]), modes, info
        return replace(sol, status=Status.INFEASIBLE), None, info
    milp_ok = sol.status.has_solution and _agrees(sol.objective, cert.objective)
    proved = [s for s, ok in ((sol.solver, sol.status == Status.OPTIMAL), (cert.solver, True)) if ok]
    info["proved_by"] = " and ".join(proved)
    if sol.status == Status.OPTIMAL and not milp_ok:
        info["disagreement"] = (f"the MILP proved {sol.objective:.9g}, the exact DP "
                                f"{cert.objective:.9g}")
        return replace(sol, status=Status.ERROR, message=info["disagreement"]), modes, info
    if milp_ok:
        return replace(sol, status=Status.OPTIMAL), modes, info
    info["answer_from"] = cert.solver
    note = (f"{sol.solver} stopped at {sol.objective:.6g} (bound {sol.bound:.6g}); "
            if sol.objective is not None and sol.bound is not None else
            f"{sol.solver}: {sol.message or sol.status.value}; ")
    cert = replace(cert, message=note + f"the exact DP certified {cert.objective:.6g} in "
                   f"{cert.solve_s:.3g} s and its sequence is reported",
                   solve_s=sol.solve_s + cert.solve_s, build_s=sol.build_s)
    return cert, cert.levels, info

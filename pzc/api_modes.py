"""The API's path for Case-2 circuits (mode automata with a continuous circuit state).

``pzc.api`` dispatches here when a task's circuit has nodes and modes. The steps are
the same as for fixed levels — build (ModeTask + lowering), solve, check, report — with
one addition: the exact mode DP (``enumerate``) runs first as a *certificate* when a
MILP back end is asked for. If it proves the optimum within its budget, the result
says so (``certificate.proved_by``), the MILP still runs and is reported beside it, and
when the MILP did not reach the certified value the DP's sequence is the answer.

The budget that decides whether the DP certifies is a count of expanded states
(``CERTIFICATE_MAX_EXPANDED``), so the answer does not depend on the machine or its
load; wall clocks (the user's --time-limit, else ``SAFETY_TIME_LIMIT_S``) are only a
safety net, and the certificate says when one cut a search short.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Optional

from pzc.solvers import BackendRefused, SolveOptions, get_backend
from pzc.ir import Solution, Status

#: children the certificate's exact DP may generate before the MILP alone decides. A
#: count, so the same task is certified (or not) on every machine and under any load.
#: Calibrated on the examples: the largest one, two_actuators.pzs hot_start, is certified
#: after 1.18 M (3.6 s on a busy 2-core machine); 4 M leave a margin of 3.4.
CERTIFICATE_MAX_EXPANDED = 4_000_000
#: wall-clock safety net of every search here when the user gave no --time-limit; on a
#: working machine the budgets above end a search first. When it does cut a search
#: short the result says so ("cut short by the safety time limit").
SAFETY_TIME_LIMIT_S = 600.0
#: once the exact DP has proved the optimum (or infeasibility) the MILP only cross-checks
#: it: unless the user gave a time limit, it gets this many seconds (HiGHS needs ~30-240 s
#: to close the 3.3.4 gap that the DP closes in 0.07 s). It never changes the answer, only
#: whether ``proved_by`` names the MILP too.
CERTIFIED_MILP_LIMIT_S = 2.0
#: a MILP and the exact DP agree within this relative tolerance, or this tolerance
#: times the objective's scale (C·Vs², Vs or 1: exact.objective_scale), HiGHS's
#: primal feasibility tolerance on the scaled model: an optimum of 0 V proved as
#: 8.7e-14 V is the same optimum, 400 nJ and 800 nJ are not
AGREE_REL_TOL = 1e-6
AGREE_ABS_TOL = 1e-7


def lower_or_reason(task, options):
    """(Lowered, None) or (None, why the MILP back ends cannot take the task)."""
    from pzc.lower import NotLinearisable, lower

    try:
        return lower(task, options), None  # bridge: pzc.lower.lower is the one chain
    except NotLinearisable as exc:
        return None, str(exc)


def _clock(options: SolveOptions) -> tuple[float, str]:
    """(wall-clock limit of a search, how to name it when it cuts the search short)."""
    if options.time_limit is not None:
        return options.time_limit, f"--time-limit {options.time_limit:g} s"
    return SAFETY_TIME_LIMIT_S, (f"the safety time limit ({SAFETY_TIME_LIMIT_S:g} s; "
                                 "no --time-limit given)")


def _exact(task, options: SolveOptions, max_expanded: int):
    """(Solution, None) of the exact DP within ``max_expanded`` children and the clock
    of :func:`_clock`, or (None, the SearchCutShort / refusal that stopped it)."""
    from pzc.solvers.dp_circuit import solve_circuit

    limit, _ = _clock(options)
    try:
        return solve_circuit(task, replace(options, time_limit=limit), max_expanded=max_expanded), None
    except BackendRefused as exc:
        return None, exc


def _why_stopped(exc: BackendRefused, options: SolveOptions) -> str:
    """The DP's refusal, saying whether a deterministic budget or a clock ended it."""
    if getattr(exc, "by_clock", False):
        return f"search cut short by {_clock(options)[1]}: {exc}"
    return str(exc)


def _not_used(reason: str) -> dict:
    return {"status": "not used", "reason": reason}


def solve(compiled, backend: str, options: SolveOptions):
    """(Solution, mode sequence or None, certificate dict or None). The certificate's
    ``milp`` and ``exact`` are objects on every path (``status`` "not used" /
    "not applicable" with a ``reason`` when that solver did not run)."""
    task, be = compiled.discrete, get_backend(backend)
    if backend == "enumerate":
        return _enumerate_only(compiled, be, options)
    if backend == "osqp":  # a heuristic: its own checked answer, never the DP's
        return _heuristic(compiled, be, options)
    if compiled.lowered is None:  # eq 3.12 on a dynamic circuit: only the exact DP applies
        return _only_exact(compiled, backend, options)
    cert, stop = (_exact(task, options, CERTIFICATE_MAX_EXPANDED) if options.certify
                  else (None, None))
    why_not = ("switched off (--no-certify)" if not options.certify else
               _why_stopped(stop, options) + "; the MILP alone answers" if stop is not None else "")
    milp_options, milp_limit = _milp_limits(options, cert)
    sol = compiled.lowered.invert(be.solve(compiled.lowered.ir, task, milp_options))
    modes = sol.levels if sol.x is not None and sol.status.has_solution else None
    return _combine(task, sol, modes, cert, why_not, milp_limit)


def _milp_limits(options: SolveOptions, cert: Optional[Solution]) -> tuple[SolveOptions, str]:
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


def _enumerate_only(compiled, be, options: SolveOptions):
    """``--backend enumerate``: the DP answers alone; its refusal says what else could."""
    try:
        sol = be.solve(None, compiled.discrete, options)
    except BackendRefused as exc:
        raise BackendRefused(f"{_why_stopped(exc, options)}. {_advice(compiled, exc, options)}") from None
    info = {"proved_by": sol.solver if sol.status in (Status.OPTIMAL, Status.INFEASIBLE) else None,
            "milp": _not_used("--backend enumerate"), "exact": _exact_info(sol)}
    return sol, sol.levels, info


def _advice(compiled, exc: BackendRefused, options: SolveOptions) -> str:
    """What to do when the DP stopped, for what actually ran and what can run."""
    ways = ["give it more time with --time-limit"] if getattr(exc, "by_clock", False) else []
    ways.append("shorten the horizon")
    if compiled.lowered is not None:
        ways.insert(0, "use a MILP back end (`--backend highs`)")
        text = _either(ways)
        return text[0].upper() + text[1:]
    ways.append("use `energy drawn` for a MILP")
    return f"No MILP can express this task: {_either(ways)}"


def _either(ways: list) -> str:
    return ways[0] if len(ways) == 1 else ", ".join(ways[:-1]) + " or " + ways[-1]


def _only_exact(compiled, backend: str, options: SolveOptions):
    """No MILP can express the task (eq 3.12 on a dynamic circuit): the exact DP alone,
    with its full deterministic budget."""
    from pzc.solvers.dp_circuit import DEFAULT_MAX_EXPANDED

    cert, stop = _exact(compiled.discrete, options, DEFAULT_MAX_EXPANDED)
    if cert is None:
        raise BackendRefused(f"{compiled.lowering_note} The exact DP could not decide it either: "
                             f"{_why_stopped(stop, options)}. {_advice(compiled, stop, options)}")
    info = {"milp": {"status": "not applicable", "reason": compiled.lowering_note},
            "exact": _exact_info(cert),
            "proved_by": cert.solver if cert.status in (Status.OPTIMAL, Status.INFEASIBLE) else None,
            "answer_from": cert.solver}
    note = (f"{backend} cannot express this objective (eq 3.12 on a dynamic circuit is not "
            f"linear); the exact DP solved it")
    return replace(cert, message=note), cert.levels, info


def _heuristic(compiled, be, options: SolveOptions):
    """The osqp penalty method on the mode IR (pzc.solvers.penalty): no certificate
    replaces its answer; the exact DP only gives its gap (``info["gap"]``,
    :func:`pzc.certify.reference_gap`). It refuses itself when there is no IR (eq 3.12
    on a dynamic circuit)."""
    from pzc.certify import reference_gap

    ir = compiled.lowered.ir if compiled.lowered is not None else None
    sol = be.solve(ir, compiled.discrete, options)
    sol.info.update(reference_gap(compiled.discrete, compiled.lowered, sol, options))
    modes = sol.levels if sol.status.has_solution else None
    return sol, modes, {"proved_by": None,
                        "milp": _not_used("--backend osqp (a heuristic answers for itself)"),
                        "exact": _not_used("a heuristic's answer; its gap to the exact DP is in solver_info")}


def _agrees(a: Optional[float], b: Optional[float], scale: float) -> bool:
    """Same optimum up to solver tolerances: relative, or absolute in units of the
    objective's scale (AGREE_REL_TOL, AGREE_ABS_TOL)."""
    if a is None or b is None:
        return False
    return abs(a - b) <= max(AGREE_REL_TOL * max(abs(a), abs(b)), AGREE_ABS_TOL * scale)


def _exact_info(cert: Solution) -> dict:
    return {"solver": cert.solver, "status": cert.status.value, "objective": cert.objective,
            "solve_s": cert.solve_s, "nodes": cert.nodes}


def _combine(task, sol: Solution, modes, cert: Optional[Solution], why_not: str, milp_limit: str):
    """Pick the answer and say who proved what."""
    from pzc.solvers.exact import objective_scale

    info = {"milp": {"solver": sol.solver, "status": sol.status.value, "objective": sol.objective,
                     "bound": sol.bound, "solve_s": sol.solve_s, "time_limit": milp_limit}}
    if sol.info.get("limit") is not None:
        info["milp"]["stopped_by"] = milp_limit if sol.info["limit"] == "time" else sol.message
    usable = cert is not None and cert.status in (Status.OPTIMAL, Status.INFEASIBLE)
    if not usable:
        info["proved_by"] = sol.solver if sol.status in (Status.OPTIMAL, Status.INFEASIBLE) else None
        info["exact"] = _exact_info(cert) if cert is not None else _not_used(why_not or "not run")
        if sol.info.get("limit") == "time" and not sol.status.has_solution:
            sol = replace(sol, message=f"{sol.solver}: {sol.message} ({milp_limit}); "
                          f"exact DP: {why_not or cert.message}")
        return sol, modes, info
    info["exact"] = _exact_info(cert)
    if cert.status == Status.INFEASIBLE:
        info["proved_by"] = (f"{sol.solver} and {cert.solver}" if sol.status == Status.INFEASIBLE
                             else cert.solver)
        if sol.status.has_solution:  # the two disagree: report, never hide
            info["disagreement"] = "the exact DP proves the task infeasible, the MILP found a solution"
            return replace(sol, status=Status.ERROR, message=info["disagreement"]), modes, info
        message = sol.message if sol.status == Status.INFEASIBLE else cert.message
        return replace(sol, status=Status.INFEASIBLE, message=message), None, info
    milp_ok = sol.status.has_solution and _agrees(sol.objective, cert.objective, objective_scale(task))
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

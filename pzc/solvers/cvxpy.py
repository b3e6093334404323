"""cvxpy back end: the IR as one vector variable and three sparse matrix constraints.

One ``cp.Variable(n)`` carries the column bounds (``bounds=[lb, ub]``, passed to HiGHS as
column bounds) and marks binary and integer columns with cvxpy's per-index ``integer``
attribute (binaries are integer columns clipped to [0, 1]). Rows are split by type —
equalities, upper-bounded, lower-bounded (a ranged row appears in both) — and each group
is one sparse ``A_group @ x`` constraint: no Python loop over rows or nonzeros. The
default solver is HiGHS; ``options.solver`` picks any of ``cp.installed_solvers()``.
"""
from __future__ import annotations

import time
import warnings
from functools import lru_cache

import numpy as np

from pzc.solvers.base import (BackendRefused, BackendUnavailable, SolveOptions, limit_outcome,
                                modules_available)
from pzc.solvers.highs import MIQP_REFUSAL, canonical_csr, integer_bounds
from pzc.ir import IRModel, Solution, Status

LIMIT = "limit"  # FEASIBLE when the solver holds a solution, else TIME_LIMIT or UNKNOWN
_HIGHS_SOLUTION_FEASIBLE = 2  # HiGHS kSolutionStatusFeasible

# cvxpy status string -> (pzc status, message)
STATUS_TABLE: dict[str, tuple[object, str]] = {
    "optimal": (Status.OPTIMAL, ""),
    "optimal_inaccurate": (Status.FEASIBLE, "solver reports an inaccurate optimum"),
    "infeasible": (Status.INFEASIBLE, "solver proved the model infeasible"),
    "infeasible_inaccurate": (Status.INFEASIBLE, "solver reports (inaccurate) infeasibility"),
    "unbounded": (Status.ERROR, "the model is unbounded (a variable bound is missing)"),
    "unbounded_inaccurate": (Status.ERROR, "the model seems unbounded"),
    "infeasible_or_unbounded": (Status.ERROR, "the model is infeasible or unbounded"),
    "user_limit": (LIMIT, "time or iteration limit reached"),
    "solver_error": (Status.ERROR, "the solver failed"),
}


def _solver_kwargs(solver: str, options: SolveOptions) -> dict:
    """Gap, time-limit and thread settings in each solver's own vocabulary."""
    o = options
    if solver == "HIGHS":
        kw = {"mip_rel_gap": o.mip_rel_gap, "mip_abs_gap": o.mip_abs_gap}
        if o.time_limit is not None:
            kw["time_limit"] = float(o.time_limit)
        if o.threads is not None:
            kw["threads"] = int(o.threads)
        if not o.verbose:
            kw["output_flag"] = False
        kw.update(dict(o.highs_options))
        return kw
    if solver == "SCIPY":
        opts = {"mip_rel_gap": o.mip_rel_gap, "disp": bool(o.verbose)}
        if o.time_limit is not None:
            opts["time_limit"] = float(o.time_limit)
        return {"scipy_options": opts}
    if solver == "SCIP":
        params = {"limits/gap": o.mip_rel_gap, "limits/absgap": o.mip_abs_gap}
        if o.time_limit is not None:
            params["limits/time"] = float(o.time_limit)
        return {"scip_params": params}
    if solver == "GUROBI":
        kw = {"MIPGap": o.mip_rel_gap, "MIPGapAbs": o.mip_abs_gap}
        if o.time_limit is not None:
            kw["TimeLimit"] = float(o.time_limit)
        if o.threads is not None:
            kw["Threads"] = int(o.threads)
        return kw
    if solver == "CPLEX":
        params = {"mip.tolerances.mipgap": o.mip_rel_gap,
                  "mip.tolerances.absmipgap": o.mip_abs_gap}
        if o.time_limit is not None:
            params["timelimit"] = float(o.time_limit)
        return {"cplex_params": params}
    if solver == "CBC":
        kw = {"allowableFractionGap": o.mip_rel_gap, "allowableGap": o.mip_abs_gap}
        if o.time_limit is not None:
            kw["maximumSeconds"] = int(max(1, round(o.time_limit)))
        return kw
    return {}


def _mi_capable(cp, solver: str, quadratic: bool) -> bool:
    from cvxpy.reductions.solvers import defines

    if quadratic:
        qp = defines.SOLVER_MAP_QP.get(solver)
        return solver in defines.MI_SOCP_SOLVERS or bool(qp is not None and qp.MIP_CAPABLE)
    return solver in defines.MI_SOLVERS


def build_problem(ir: IRModel):
    """(problem, values) for the IR; ``values()`` gives x in IR column order after a solve."""
    import cvxpy as cp
    import scipy.sparse as sp

    n = ir.n_vars
    lb, ub, is_int = integer_bounds(ir)
    # one Variable per kind (cvxpy marks a whole Variable integer); columns of A split alike
    groups = [(np.flatnonzero(~is_int), {}), (np.flatnonzero(is_int), {"integer": True})]
    A = canonical_csr(ir.A).tocsc()
    parts = []  # (column indices, cvxpy variable, A's columns)
    for idx, attrs in groups:
        if idx.size:
            var = cp.Variable(idx.size, bounds=[lb[idx], ub[idx]], **attrs)
            parts.append((idx, var, A[:, idx].tocsr()))

    def linear(rows: np.ndarray, sign: np.ndarray | None = None):
        """sum over variable kinds of (sign * A[rows]) @ v, one matmul per kind."""
        terms = []
        for _, v, M in parts:
            block = M[rows] if sign is None else sp.diags(sign) @ M[rows]
            terms.append(block @ v)
        return sum(terms[1:], terms[0])

    lo, hi = np.asarray(ir.row_lo, float), np.asarray(ir.row_hi, float)
    eq = lo == hi
    up = np.flatnonzero(np.isfinite(hi) & ~eq)
    dn = np.flatnonzero(np.isfinite(lo) & ~eq)
    cons = []
    if parts:
        if eq.any():
            cons.append(linear(eq) == lo[eq])
        if up.size or dn.size:  # one stacked G x <= h: fewer atoms for cvxpy to canonicalise
            rows = np.concatenate([up, dn])
            sign = np.concatenate([np.ones(up.size), -np.ones(dn.size)])
            cons.append(linear(rows, sign) <= np.concatenate([hi[up], -lo[dn]]))

    expr = cp.Constant(float(ir.c0))
    for idx, v, _ in parts:
        expr = expr + ir.c[idx] @ v
    if ir.is_quadratic and parts:
        perm = np.concatenate([idx for idx, _, _ in parts])
        z = parts[0][1] if len(parts) == 1 else cp.hstack([v for _, v, _ in parts])
        Q = sp.csr_matrix(ir.Q)
        Qs = ((Q + Q.T) * 0.5).tocsr()[perm][:, perm].tocsc()
        if ir.sense == "max":
            expr = expr - 0.5 * cp.quad_form(z, -Qs, assume_PSD=True)
        else:
            expr = expr + 0.5 * cp.quad_form(z, Qs, assume_PSD=True)
    objective = cp.Maximize(expr) if ir.sense == "max" else cp.Minimize(expr)

    def values() -> np.ndarray | None:
        """x in IR column order, or None when the solver returned no values."""
        x = np.zeros(n)
        for idx, v, _ in parts:
            if v.value is None:
                return None
            x[idx] = np.asarray(v.value, dtype=float).reshape(-1)
        return x

    return cp.Problem(objective, cons), values


@lru_cache(maxsize=1)
def _installed_solvers() -> tuple:
    """cvxpy probes ~180 module specs per call (6 ms); the answer does not change."""
    import cvxpy as cp

    return tuple(cp.installed_solvers())


class CvxpyBackend:
    name = "cvxpy"
    description = "cvxpy with sparse matrix constraints; HiGHS by default, any installed solver"
    capabilities = frozenset({"integer", "quadratic", "exact"})
    requires = ("cvxpy", "highspy")
    default_solver = "HIGHS"

    def available(self) -> bool:
        return modules_available(self.requires)

    def solve(self, ir: IRModel, task=None, options: SolveOptions = SolveOptions()) -> Solution:
        import cvxpy as cp

        solver = (options.solver or self.default_solver).upper()
        installed = _installed_solvers()
        if solver not in installed:
            raise BackendUnavailable(
                f"cvxpy solver {options.solver!r} is not installed; installed: "
                f"{', '.join(installed)} (see https://www.cvxpy.org/install/ for others)"
            )
        if ir.is_mip and ir.is_quadratic and solver == "HIGHS":
            # no MIQP in HiGHS: the highs back end's outer approximation on highspy
            from pzc.solvers.highs_oa import solve_oa

            sol = solve_oa(ir, task, options)
            sol.info["route"] = "cvxpy with HIGHS: outer approximation on highspy (no cvxpy problem)"
            return sol
        if ir.is_mip and not _mi_capable(cp, solver, ir.is_quadratic):
            capable = [s for s in installed if _mi_capable(cp, s, ir.is_quadratic)]
            what = "mixed-integer QPs" if ir.is_quadratic else "mixed-integer programs"
            msg = f"cvxpy solver {solver} does not solve {what}; installed ones that do: " \
                  f"{', '.join(capable) or 'none'}."
            if ir.is_quadratic:
                msg += " " + MIQP_REFUSAL
            raise BackendRefused(msg)
        if solver == "HIGHS" and not options.verbose:
            from pzc.solvers.quiet import absorb_highs_banner

            absorb_highs_banner()

        t0 = time.perf_counter()
        prob, values = build_problem(ir)
        t1 = time.perf_counter()
        try:
            with warnings.catch_warnings():  # the status below says it, with the reason
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                prob.solve(solver=solver, verbose=options.verbose, ignore_dpp=True,  # no parameters
                           **_solver_kwargs(solver, options))
        except cp.error.SolverError as exc:
            t2 = time.perf_counter()
            return Solution(Status.ERROR, solver=solver.lower(), message=f"cvxpy: {exc}",
                            build_s=t1 - t0, solve_s=t2 - t1)
        t2 = time.perf_counter()
        compile_s = float(getattr(prob, "compilation_time", None) or 0.0)
        build_s, solve_s = (t1 - t0) + compile_s, (t2 - t1) - compile_s

        status, message = STATUS_TABLE.get(
            str(prob.status), (Status.ERROR, f"unmapped cvxpy status {prob.status!r}")
        )
        x = values()
        has_values = x is not None and _holds_solution(prob)
        limit = None
        if status == LIMIT:
            # cvxpy says user_limit for every HiGHS limit; with a time limit set, that one
            limit = "time" if options.time_limit is not None else "other"
            message = "time limit reached" if limit == "time" else message
            status, message = limit_outcome(has_values, limit == "time", message)
        sol = Solution(status, solver=solver.lower(), message=message,
                       build_s=build_s, solve_s=solve_s, info={"cvxpy_status": prob.status})
        if limit is not None:
            sol.info["limit"] = limit
        if status.has_solution:
            if not has_values:
                sol.status, sol.message = Status.ERROR, f"{prob.status} without values"
                return sol
            sol.x = x
            sol.objective = float(prob.value)
            if not ir.is_mip and status == Status.OPTIMAL:
                sol.bound = sol.objective
        stats = prob.solver_stats
        extra = getattr(stats, "extra_stats", None)
        if ir.is_mip and extra is not None:
            _read_highs_extra(sol, extra, -1.0 if ir.sense == "max" else 1.0)
        if getattr(stats, "num_iters", None) is not None:
            sol.info["iterations"] = stats.num_iters
        return sol


def _holds_solution(prob) -> bool:
    """Did the solver end with a primal solution? At a limit cvxpy fills the variables
    from HiGHS's column values even when HiGHS has none (zeros, objective 0 and bound
    -inf), so HiGHS's own primal solution status decides when it is available."""
    extra = getattr(prob.solver_stats, "extra_stats", None)
    info = extra.get("info") if isinstance(extra, dict) else extra
    status = getattr(info, "primal_solution_status", None)
    return status is None or int(status) == _HIGHS_SOLUTION_FEASIBLE


def _read_highs_extra(sol: Solution, extra, sign: float) -> None:
    """Dual bound and node count when the solver hands back HiGHS's info object. cvxpy
    hands HiGHS ``min sign*f - offset``; the offset is recovered from the incumbent."""
    try:
        info = extra.get("info") if isinstance(extra, dict) else extra
        bound = getattr(info, "mip_dual_bound", None)
        nodes = getattr(info, "mip_node_count", None)
        inc = getattr(info, "objective_function_value", None)
        if bound is not None and np.isfinite(bound) and sol.objective is not None and inc is not None:
            offset = sign * sol.objective - float(inc)
            sol.bound = sign * (float(bound) + offset)
        if nodes is not None:
            sol.nodes = int(nodes)
    except Exception:
        pass

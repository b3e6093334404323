"""cvxpy back end: the IR as one vector variable and three sparse matrix constraints.

One ``cp.Variable(n)`` carries the column bounds (``bounds=[lb, ub]``, passed to HiGHS as
column bounds) and marks binary and integer columns with cvxpy's per-index ``integer``
attribute (binaries are integer columns clipped to [0, 1]). Rows are split by type —
equalities, upper-bounded, lower-bounded (a ranged row appears in both) — and each group
is one sparse ``A_group @ x`` constraint: no Python loop over rows or nonzeros. The
default solver is HiGHS; ``options.solver`` picks any of ``cp.installed_solvers()``.

Re-solves (the receding horizon's row shifts, the robust design's tolerance bisection)
change only bounds: the second time a model of the same structure comes (the matrix,
objective and kinds, :func:`structure_key`), it is built with its column and row bounds
as ``cp.Parameter``s, a DPP problem that cvxpy canonicalises once; every later solve of
that structure only sets the parameter values (:func:`reusable_problem`).
"""
from __future__ import annotations

import hashlib
import time
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from pzc.solvers.base import (BackendRefused, BackendUnavailable, SolveOptions, limit_outcome,
                                modules_available, start_report)
from pzc.solvers.highs import MIQP_REFUSAL, canonical_csr, integer_bounds
from pzc.ir import IRModel, Solution, Status

LIMIT = "limit"  # FEASIBLE when the solver holds a solution, else TIME_LIMIT or UNKNOWN
_HIGHS_SOLUTION_FEASIBLE = 2  # HiGHS kSolutionStatusFeasible
#: cvxpy solvers that start from the variables' values with ``warm_start=True`` (cvxpy's
#: HIGHS interface starts only from its own previous solve, so it gets no start)
VALUE_WARM_START = ("GUROBI", "XPRESS")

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


def build_problem(ir: IRModel, parametric: bool = False, start=None):
    """(problem, values) for the IR; ``values()`` gives x in IR column order after a solve.

    ``parametric``: the column bounds and the row bounds are ``cp.Parameter``s (the
    problem is DPP, so cvxpy canonicalises it once and a re-solve with new values only
    refills the solver's data: :func:`reusable_problem`); ``values.parameters`` then holds
    them in the order of :func:`_bound_values`. ``start`` (a :class:`pzc.ir.Start`)
    becomes the variables' values (a warm start)."""
    import cvxpy as cp
    import scipy.sparse as sp

    n = ir.n_vars
    _, _, is_int = integer_bounds(ir)
    # one Variable per kind (cvxpy marks a whole Variable integer); columns of A split alike
    groups = [(np.flatnonzero(~is_int), {}), (np.flatnonzero(is_int), {"integer": True})]
    A = canonical_csr(ir.A).tocsc()
    lo, hi = np.asarray(ir.row_lo, float), np.asarray(ir.row_hi, float)
    eq = lo == hi
    up = np.flatnonzero(np.isfinite(hi) & ~eq)
    dn = np.flatnonzero(np.isfinite(lo) & ~eq)
    layout = _BoundLayout(tuple(idx for idx, _ in groups if idx.size), eq, up, dn)
    given = iter(_bound_values(ir, layout))
    parameters = []

    def bound():
        """The next bound array, as a constant or as a Parameter holding it."""
        value = next(given)
        if not parametric:
            return value
        parameters.append(cp.Parameter(value.shape, value=value))
        return parameters[-1]

    parts = []  # (column indices, cvxpy variable, A's columns)
    for idx, attrs in groups:
        if idx.size:
            var = cp.Variable(idx.size, bounds=[bound(), bound()], **attrs)
            if start is not None:
                var.value = np.asarray(start.x, float)[idx]
            parts.append((idx, var, A[:, idx].tocsr()))

    def linear(rows: np.ndarray, sign: np.ndarray | None = None):
        """sum over variable kinds of (sign * A[rows]) @ v, one matmul per kind."""
        terms = []
        for _, v, M in parts:
            block = M[rows] if sign is None else sp.diags(sign) @ M[rows]
            terms.append(block @ v)
        return sum(terms[1:], terms[0])

    cons = []
    if parts:
        if eq.any():
            cons.append(linear(eq) == bound())
        if up.size or dn.size:  # one stacked G x <= h: fewer atoms for cvxpy to canonicalise
            rows = np.concatenate([up, dn])
            sign = np.concatenate([np.ones(up.size), -np.ones(dn.size)])
            cons.append(linear(rows, sign) <= bound())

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

    values.parameters, values.layout = tuple(parameters), layout
    return cp.Problem(objective, cons), values


# ------------------------------------------------- re-solves: one canonicalisation (DPP)
@dataclass(frozen=True)
class _BoundLayout:
    """Which columns and rows each bound array of :func:`_bound_values` covers."""

    groups: tuple  # column indices of each variable kind (continuous, integer) present
    eq: np.ndarray  # rows with lo == hi
    up: np.ndarray  # finite upper bounds of the other rows
    dn: np.ndarray  # finite lower bounds of the other rows


def _bound_values(ir: IRModel, layout: _BoundLayout) -> list[np.ndarray]:
    """The IR's numbers that re-solves change, in the order :func:`build_problem` uses
    them: per variable kind its lower and upper column bounds, then the equality rows'
    right-hand side (if any), then the stacked G x <= h right-hand side (if any)."""
    lb, ub, _ = integer_bounds(ir)
    lo, hi = np.asarray(ir.row_lo, float), np.asarray(ir.row_hi, float)
    out = [b[idx] for idx in layout.groups for b in (lb, ub)]
    if layout.eq.any():
        out.append(lo[layout.eq])
    if layout.up.size or layout.dn.size:
        out.append(np.concatenate([hi[layout.up], -lo[layout.dn]]))
    return out


#: structures solved recently -> their parametric problem (None: solved once, without
#: parameters). A model whose structure comes back is a re-solve (receding horizon,
#: robust bisection): it is built once more with parameters and from then on only the
#: parameter values change. A one-off solve never pays for parameters.
_STRUCTURES: "OrderedDict[str, object]" = OrderedDict()
_STRUCTURES_KEPT = 4


def structure_key(ir: IRModel) -> str:
    """A digest of everything of the IR that a parametric problem fixes: sizes, the
    matrix, objective, variable kinds and which row bounds are finite or equal (so the
    same rows are equalities and the same ones are stacked as G x <= h)."""
    A = canonical_csr(ir.A)
    lo, hi = np.asarray(ir.row_lo, float), np.asarray(ir.row_hi, float)
    _, _, is_int = integer_bounds(ir)
    h = hashlib.blake2b(digest_size=20)
    for arr in (np.array([ir.n_vars, A.shape[0], ir.c0]), A.indptr, A.indices, A.data,
                np.asarray(ir.c, float), is_int, lo == hi, np.isfinite(lo), np.isfinite(hi)):
        h.update(np.ascontiguousarray(arr).tobytes())
    h.update(ir.sense.encode())
    if ir.is_quadratic:
        import scipy.sparse as sp

        Q = sp.csr_matrix(ir.Q)
        for arr in (Q.indptr, Q.indices, Q.data):
            h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def reusable_problem(ir: IRModel):
    """(problem, values, parametric) for the IR: a new problem without parameters the
    first time a structure is seen, the parametric problem of that structure (built on
    its second solve) with the IR's bounds as parameter values afterwards."""
    key = structure_key(ir)
    known = _STRUCTURES.pop(key, False)
    if known is False:
        _keep(key, None)
        prob, values = build_problem(ir)
        return prob, values, False
    if known is None:
        known = build_problem(ir, parametric=True)
        if not known[0].is_dpp():  # cvxpy would canonicalise every solve anyway
            _keep(key, None)
            prob, values = build_problem(ir)
            return prob, values, False
    prob, values = known
    for p, v in zip(values.parameters, _bound_values(ir, values.layout)):
        p.value = v
    _keep(key, known)
    return prob, values, True


def _keep(key: str, entry) -> None:
    _STRUCTURES[key] = entry
    while len(_STRUCTURES) > _STRUCTURES_KEPT:
        _STRUCTURES.popitem(last=False)


def forget_structures() -> None:
    """Drop every remembered structure (the next solve of each builds a new problem)."""
    _STRUCTURES.clear()


@lru_cache(maxsize=1)
def _installed_solvers() -> tuple:
    """cvxpy probes ~180 module specs per call (6 ms); the answer does not change."""
    import cvxpy as cp

    return tuple(cp.installed_solvers())


class CvxpyBackend:
    name = "cvxpy"
    description = "cvxpy with sparse matrix constraints; HiGHS by default, any installed solver"
    capabilities = frozenset({"integer", "quadratic", "exact", "start"})
    requires = ("cvxpy", "highspy")
    default_solver = "HIGHS"

    def available(self) -> bool:
        return modules_available(self.requires)

    def takes_start(self, options: SolveOptions) -> bool:
        """Does the chosen solver start from the variables' values?"""
        return (options.solver or self.default_solver).upper() in VALUE_WARM_START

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

        warm = options.start is not None and solver in VALUE_WARM_START
        t0 = time.perf_counter()
        if warm:  # a start is this model's own: a fresh problem carries it
            (prob, values), parametric = build_problem(ir, start=options.start), False
        else:
            prob, values, parametric = reusable_problem(ir)
        t1 = time.perf_counter()
        try:
            # an accuracy warning reaches the Result as a structured warning (pzc.solvers.quiet);
            # warm_start only with a start of our own: a reused problem would otherwise hand
            # HiGHS the previous re-solve's answer (cvxpy's solver cache), and the search
            # would differ from a fresh solve's
            prob.solve(solver=solver, verbose=options.verbose, ignore_dpp=not parametric,
                       warm_start=warm, **_solver_kwargs(solver, options))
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
        if parametric:  # a re-solve: new parameter values, no new canonicalisation
            sol.info["reused_problem"] = True
        if options.start is not None:
            sol.info["warm_start"] = start_report(warm, "" if warm else
                                                  f"cvxpy's {solver} interface takes no start")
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

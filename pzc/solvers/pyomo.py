"""Pyomo back end: the IR becomes a ConcreteModel, solved by HiGHS or any Pyomo solver.

One indexed variable ``x[0..n-1]`` with per-column domain and bounds; one indexed
constraint ``rows[i]`` over the IR rows i that constrain something, each a
``LinearExpression`` built straight from row i's CSR slice (equality when lo == hi,
one-sided when a side is infinite); a linear (or quadratic) objective. The default solver is HiGHS through Pyomo's solver interface
``pyomo.contrib.solver`` (factory name ``highs``). ``options.solver`` picks any other
installed Pyomo solver: names of the new interface (``scip_direct``, ``gurobi_direct``, ...)
or of the classic ``SolverFactory`` (``glpk``, ``cbc``, ``scip``, ``gurobi``, ``cplex``, ...).
"""
from __future__ import annotations

import math
import time

import numpy as np

from pzc.solvers.base import (BackendRefused, BackendUnavailable, SolveOptions, limit_outcome,
                                modules_available, start_report)
from pzc.solvers.highs import MIQP_REFUSAL, canonical_csr, integer_bounds
from pzc.ir import IRModel, Solution, Status, VarKind

# --------------------------------------------------------------- status tables
LIMIT = "limit"  # FEASIBLE if the solver holds a solution, else TIME_LIMIT or UNKNOWN
#: terminations that mean the time limit (the other limits give UNKNOWN without a solution)
TIME_LIMITS = ("maxTimeLimit",)

# pyomo.contrib.solver.common.results.TerminationCondition name -> pzc status
CONTRIB_TERMINATION: dict[str, object] = {
    "convergenceCriteriaSatisfied": Status.OPTIMAL,
    "provenInfeasible": Status.INFEASIBLE,
    "locallyInfeasible": Status.INFEASIBLE,
    "maxTimeLimit": LIMIT,
    "iterationLimit": LIMIT,
    "objectiveLimit": LIMIT,
    "minStepLength": LIMIT,
    "interrupted": LIMIT,
    "unbounded": Status.ERROR,
    "infeasibleOrUnbounded": Status.ERROR,
    "error": Status.ERROR,
    "licensingProblems": Status.ERROR,
    "emptyModel": Status.OPTIMAL,
    "unknown": Status.UNKNOWN,
}

# pyomo.opt.TerminationCondition (classic SolverFactory) name -> pzc status
LEGACY_TERMINATION: dict[str, object] = {
    "optimal": Status.OPTIMAL,
    "globallyOptimal": Status.OPTIMAL,
    "locallyOptimal": Status.OPTIMAL,
    "feasible": Status.FEASIBLE,
    "infeasible": Status.INFEASIBLE,
    "maxTimeLimit": LIMIT,
    "maxIterations": LIMIT,
    "maxEvaluations": LIMIT,
    "minFunctionValue": LIMIT,
    "minStepLength": LIMIT,
    "userInterrupt": LIMIT,
    "resourceInterrupt": LIMIT,
    "licensingProblems": Status.ERROR,
    "unbounded": Status.ERROR,
    "infeasibleOrUnbounded": Status.ERROR,
    "invalidProblem": Status.ERROR,
    "solverFailure": Status.ERROR,
    "internalSolverError": Status.ERROR,
    "intermediateNonInteger": Status.ERROR,
    "noSolution": Status.ERROR,
    "error": Status.ERROR,
    "other": Status.ERROR,
    "unknown": Status.UNKNOWN,
}

def _at_limit(status, has_sol: bool, tc: str):
    """(status, message, kind of limit or None) for a Pyomo termination ``tc``."""
    message = "" if status == Status.OPTIMAL else f"Pyomo termination: {tc}"
    if status != LIMIT:
        return status, message, None
    timed_out = tc in TIME_LIMITS
    status, message = limit_outcome(has_sol, timed_out, message)
    return status, message, "time" if timed_out else "other"


# option names of classic solvers: (relative gap, absolute gap, time limit, threads)
LEGACY_OPTIONS: dict[str, tuple] = {
    "glpk": ("mipgap", None, "tmlim", None),
    "cbc": ("ratioGap", "allowableGap", "seconds", "threads"),
    "scip": ("limits/gap", "limits/absgap", "limits/time", None),
    "gurobi": ("MIPGap", "MIPGapAbs", "TimeLimit", "Threads"),
    "gurobi_direct": ("MIPGap", "MIPGapAbs", "TimeLimit", "Threads"),
    "gurobi_persistent": ("MIPGap", "MIPGapAbs", "TimeLimit", "Threads"),
    "cplex": ("mipgap", "mip_tolerances_absmipgap", "timelimit", "threads"),
    "cplex_direct": ("mip.tolerances.mipgap", "mip.tolerances.absmipgap", "timelimit", "threads"),
    "xpress": ("miprelstop", "mipabsstop", "maxtime", "threads"),
}

INSTALL_HINT = {
    "glpk": "install GLPK (apt install glpk-utils, conda install glpk)",
    "cbc": "install CBC (apt install coinor-cbc, conda install coincbc)",
    "scip": "install SCIP (pip install pyscipopt for scip_direct, or the scip executable)",
    "scip_direct": "pip install pyscipopt",
    "scip_persistent": "pip install pyscipopt",
    "gurobi": "pip install gurobipy (needs a Gurobi licence)",
    "gurobi_direct": "pip install gurobipy (needs a Gurobi licence)",
    "gurobi_persistent": "pip install gurobipy (needs a Gurobi licence)",
    "cplex": "pip install cplex (needs a CPLEX licence)",
    "highs": "pip install highspy",
}

# solvers known to handle a quadratic objective with integer variables
MIQP_SOLVERS = {"scip", "scip_direct", "scip_persistent", "gurobi", "gurobi_direct",
                "gurobi_persistent", "cplex", "cplex_direct", "xpress"}


# --------------------------------------------------------------- model building
def build_model(ir: IRModel):
    """The IR as a Pyomo ConcreteModel with ``x`` (variables), ``rows``, ``obj``.

    Built with Python's garbage collector paused (Pyomo's ``PauseGC``, as Pyomo's own
    writers do): the model is tens of thousands of new objects, and in a process that
    already holds many (a compile's), each collection they trigger walks all of them."""
    from pyomo.common.gc_manager import PauseGC

    with PauseGC():
        return _build_model(ir)


def _build_model(ir: IRModel):
    import pyomo.environ as pyo
    from pyomo.core.expr.numeric_expr import LinearExpression

    n = ir.n_vars
    lb, ub, _ = integer_bounds(ir)
    kinds = np.asarray(ir.kinds)
    model = pyo.ConcreteModel(name=ir.name)
    model.x = pyo.Var(range(n), dense=True)
    xs = list(model.x.values())
    # a new variable is real and unbounded: set only what differs (each setter is ~5 us),
    # and a binary's domain already bounds it to [0, 1]
    domain = {int(VarKind.BINARY): pyo.Binary, int(VarKind.INTEGER): pyo.Integers}
    for j in np.flatnonzero(kinds != int(VarKind.CONTINUOUS)).tolist():
        xs[j].domain = domain[int(kinds[j])]
    binary = kinds == int(VarKind.BINARY)
    for j in np.flatnonzero(np.isfinite(lb) & ~(binary & (lb <= 0))).tolist():
        xs[j].setlb(float(lb[j]))
    for j in np.flatnonzero(np.isfinite(ub) & ~(binary & (ub >= 1))).tolist():
        xs[j].setub(float(ub[j]))
    xarr = np.empty(n, dtype=object)
    xarr[:] = xs

    A = canonical_csr(ir.A)
    indptr, indices, data = A.indptr.tolist(), A.indices, A.data.tolist()
    row_lo, row_hi = ir.row_lo.tolist(), ir.row_hi.tolist()

    def row(i: int):
        s, e = indptr[i], indptr[i + 1]
        lo, hi = row_lo[i], row_hi[i]
        body = LinearExpression(
            constant=0.0, linear_coefs=data[s:e], linear_vars=xarr[indices[s:e]].tolist()
        )
        if lo == hi:
            return body == lo
        return (lo if lo > -math.inf else None, body, hi if hi < math.inf else None)

    # one indexed constraint over the IR rows that constrain something (a free row does
    # not), its index the IR row: built in one pass, half the cost of a ConstraintList
    kept = np.flatnonzero(np.isfinite(ir.row_lo) | np.isfinite(ir.row_hi)).tolist()
    model.rows = pyo.Constraint(kept, rule=lambda _, i: row(i))

    nz = np.flatnonzero(ir.c) if ir.c.size else np.zeros(0, dtype=int)
    obj = LinearExpression(
        constant=float(ir.c0), linear_coefs=ir.c[nz].tolist(), linear_vars=xarr[nz].tolist()
    )
    if ir.is_quadratic:
        import scipy.sparse as sp

        Q = sp.csr_matrix(ir.Q)
        U = sp.triu((Q + Q.T) * 0.5, format="coo")
        coef = np.where(U.row == U.col, 0.5 * U.data, U.data)  # ½xᵀQx, i <= j
        keep = coef != 0
        quad = pyo.quicksum(
            (float(a) * xs[i] * xs[j]
             for a, i, j in zip(coef[keep], U.row[keep].tolist(), U.col[keep].tolist()))
        )
        obj = obj + quad
    sense = pyo.maximize if ir.sense == "max" else pyo.minimize
    model.obj = pyo.Objective(expr=obj, sense=sense)
    return model, xs


def _values(xs, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """Variable values; a column the solver never saw (in no row, not in the objective)
    gets the feasible value closest to 0."""
    vals = np.array([np.nan if v.value is None else v.value for v in xs], dtype=float)
    missing = np.isnan(vals)
    if missing.any():
        vals[missing] = np.clip(0.0, lb[missing], ub[missing])
        vals[missing] = np.where(np.isfinite(vals[missing]), vals[missing], 0.0)
    return vals


def _outer_approximation(ir: IRModel, task, options: SolveOptions) -> Solution:
    """A mixed-integer QP with the solver HiGHS: the highs back end's outer approximation
    (pzc.solvers.highs_oa) on highspy directly -- the Pyomo model is not built, and the
    solver name "highs-oa" and ``info["route"]`` say so."""
    from pzc.solvers.highs_oa import solve_oa

    sol = solve_oa(ir, task, options)
    sol.info["route"] = "pyomo with HiGHS: outer approximation on highspy (no Pyomo model)"
    return sol


def _mixed_standard_form(model):
    """Pyomo's standard form with one row per constraint side, each row ``<=``, ``==`` or
    ``>=`` its right-hand side (ranged rows split in two), the objective's own sense kept
    (``set_sense=None``; the default maps every objective to min).

    Pyomo 6.11 replaced the ``mixed_form=True`` flag by ``format=MIXED_STANDARD_FORM``
    and deprecates the flag with a warning; the flag is used only on older Pyomo."""
    from pyomo.repn.plugins import standard_form

    compiler = standard_form.LinearStandardFormCompiler()
    formats = getattr(standard_form, "StandardFormFormat", None)
    if formats is None:  # Pyomo < 6.11
        return compiler.write(model, mixed_form=True, set_sense=None)
    return compiler.write(model, format=formats.MIXED_STANDARD_FORM, set_sense=None)


# --------------------------------------------------------------- back end
class PyomoBackend:
    name = "pyomo"
    description = "Pyomo ConcreteModel; HiGHS by default, any installed Pyomo solver"
    capabilities = frozenset({"integer", "quadratic", "exact", "start"})
    requires = ("pyomo", "highspy")
    default_solver = "highs"

    def available(self) -> bool:
        return modules_available(self.requires)

    def solve(self, ir: IRModel, task=None, options: SolveOptions = SolveOptions()) -> Solution:
        from pzc.solvers.quiet import pyomo_log_to_stderr

        with pyomo_log_to_stderr():
            return self._solve(ir, task, options)

    def _solve(self, ir: IRModel, task, options: SolveOptions) -> Solution:
        name = options.solver or self.default_solver
        kind, solver_name = self._pick_solver(name)
        if ir.is_quadratic and ir.is_mip and solver_name == "highs":
            return _outer_approximation(ir, task, options)
        if ir.is_quadratic and ir.is_mip and solver_name not in MIQP_SOLVERS:
            raise BackendRefused(
                f"solver {solver_name!r} does not solve mixed-integer QPs. " + MIQP_REFUSAL
            )
        if solver_name == "highs" and not options.verbose:
            from pzc.solvers.quiet import absorb_highs_banner

            absorb_highs_banner()
        t0 = time.perf_counter()
        model, xs = build_model(ir)
        started = set_start_values(xs, options.start)
        build_s = time.perf_counter() - t0
        lb, ub, _ = integer_bounds(ir)
        if solver_name == "highs" and not ir.is_quadratic:
            sol = self._solve_standard_form(model, xs, lb, ub, options)
        elif kind == "contrib":
            sol = self._solve_contrib(solver_name, model, xs, lb, ub, options)
        else:
            sol = self._solve_legacy(solver_name, model, xs, lb, ub, options)
        if started and "warm_start" not in sol.info:
            sol.info["warm_start"] = start_report(False, f"Pyomo's {solver_name} interface takes no start")
        sol.build_s += build_s
        sol.solver = solver_name
        if ir.is_mip is False and sol.status == Status.OPTIMAL and sol.bound is None:
            sol.bound = sol.objective
        return sol

    # ------------------------------------------------------------ solver choice
    @staticmethod
    def _pick_solver(name: str) -> tuple[str, str]:
        """('contrib' | 'legacy', solver name), or BackendUnavailable saying how to install."""
        import pyomo.environ as pyo  # registers the solver plugins
        from pyomo.contrib.solver.common.factory import SolverFactory as ContribFactory

        contrib_names = set(ContribFactory)
        candidates = [name]
        if name not in contrib_names and f"{name}_direct" in contrib_names:
            candidates.append(f"{name}_direct")
        for cand in candidates:
            if cand in contrib_names:
                try:
                    if bool(ContribFactory(cand).available()):
                        return "contrib", cand
                except Exception:
                    pass
            else:
                try:
                    if pyo.SolverFactory(cand).available(exception_flag=False):
                        return "legacy", cand
                except Exception:
                    pass
        hint = INSTALL_HINT.get(name, "install it and make sure Pyomo can find it")
        usable = sorted(
            n for n in contrib_names if _safe_available(lambda n=n: ContribFactory(n).available())
        )
        raise BackendUnavailable(
            f"Pyomo solver {name!r} is not available: {hint}. "
            f"Available through Pyomo's solver interface here: {', '.join(usable) or 'none'}"
        )

    # ------------------------------------------------------------ standard form
    def _solve_standard_form(self, model, xs, lb, ub, options: SolveOptions) -> Solution:
        """HiGHS on the matrices of Pyomo's own standard-form compiler (a vectorised walk
        of the model, several times faster than the persistent interface's per-row
        translation); statuses by the table of the highs back end."""
        import pyomo.environ as pyo
        from pyomo.common.errors import InfeasibleConstraintException

        from pzc.solvers.highs import new_highs, pass_arrays, read_solution, set_options

        t0 = time.perf_counter()
        try:
            sf = _mixed_standard_form(model)
        except InfeasibleConstraintException as exc:
            return Solution(Status.INFEASIBLE, message=f"Pyomo: {exc}",
                            build_s=time.perf_counter() - t0,
                            info={"route": "pyomo standard form + highspy"})
        cols = sf.columns
        ops = np.fromiter((r[1] for r in sf.rows), dtype=np.int8, count=len(sf.rows))
        rhs = np.asarray(sf.rhs, dtype=float)
        row_lo = np.where(ops <= 0, rhs, -np.inf)  # 0: ==, -1: >=
        row_hi = np.where(ops >= 0, rhs, np.inf)  # 1: <=
        bounds = np.array([v.bounds for v in cols], dtype=float).reshape(len(cols), 2)  # None -> nan
        col_lb = np.where(np.isnan(bounds[:, 0]), -np.inf, bounds[:, 0])
        col_ub = np.where(np.isnan(bounds[:, 1]), np.inf, bounds[:, 1])
        col_int = np.fromiter((v.is_integer() for v in cols), dtype=bool, count=len(cols))
        obj = sf.objectives[0]
        c = np.asarray(sf.c.toarray()[0], dtype=float) if sf.c.shape[0] else np.zeros(len(cols))
        c0 = float(sf.c_offset[0]) if len(sf.c_offset) else 0.0
        A = sf.A if sf.A.shape[1] == len(cols) else sf.A[:, : len(cols)]
        A = sp_csc(A)
        h = new_highs(options.verbose)
        set_options(h, options)
        pass_arrays(h, A, row_lo, row_hi, c, c0, col_lb, col_ub, col_int,
                    obj.sense == pyo.maximize, None, model.name)
        started = _start_in_columns(h, cols, options.start)
        t1 = time.perf_counter()
        h.run()
        t2 = time.perf_counter()
        sol = read_solution(h, bool(col_int.any()), len(cols), c0, True,
                            build_s=t1 - t0, solve_s=t2 - t1)
        sol.info["route"] = "pyomo standard form + highspy"
        if started is not None:
            sol.info["warm_start"] = started
        if sol.x is not None:
            pos = {id(v): j for j, v in enumerate(xs)}
            where = np.fromiter((pos[id(v)] for v in cols), dtype=np.int64, count=len(cols))
            x = np.clip(np.zeros(len(xs)), lb, ub)
            x = np.where(np.isfinite(x), x, 0.0)
            x[where] = sol.x
            sol.x = x
        return sol

    # ------------------------------------------------------------ new interface
    def _solve_contrib(self, name, model, xs, lb, ub, options: SolveOptions) -> Solution:
        from pyomo.common.timing import HierarchicalTimer
        from pyomo.contrib.solver.common.factory import SolverFactory as ContribFactory

        opt = ContribFactory(name)
        solver_options = {}
        if name == "highs" and not options.verbose:
            solver_options["output_flag"] = False
        if name == "highs":
            solver_options.update(dict(options.highs_options))
        timer = HierarchicalTimer()
        kwargs = dict(
            load_solutions=False,
            raise_exception_on_nonoptimal_result=False,
            rel_gap=options.mip_rel_gap,
            abs_gap=options.mip_abs_gap,
            time_limit=options.time_limit,
            threads=options.threads,
            solver_options=solver_options,
            timer=timer,
        )
        if options.verbose:
            import sys

            kwargs["tee"] = [sys.stderr]
        t0 = time.perf_counter()
        try:
            res = opt.solve(model, **kwargs)
        except Exception as exc:  # translation or solver failure: a status, not a crash
            return Solution(Status.ERROR, message=f"{name} via Pyomo failed: {exc}",
                            solve_s=time.perf_counter() - t0)
        wall = time.perf_counter() - t0
        optimize_s = _timer_total(timer, "optimize")
        solve_s = optimize_s if optimize_s is not None else wall
        tc = res.termination_condition.name
        status = CONTRIB_TERMINATION.get(tc, Status.ERROR)
        has_sol = res.solution_status.name in ("feasible", "optimal")
        status, message, limit = _at_limit(status, has_sol, tc)
        sol = Solution(status, message=message, solve_s=solve_s, build_s=wall - solve_s,
                       info={"termination": tc, "route": f"pyomo.contrib.solver {name}"})
        if limit is not None:
            sol.info["limit"] = limit
        if status.has_solution:
            if not has_sol:
                return Solution(Status.ERROR, message=f"{tc} but no solution was returned",
                                solve_s=solve_s, build_s=wall - solve_s)
            res.solution_loader.load_vars()
            sol.x = _values(xs, lb, ub)
            obj = res.incumbent_objective
            sol.objective = float(obj) if obj is not None else _objective(model)
            if res.objective_bound is not None and math.isfinite(res.objective_bound):
                sol.bound = float(res.objective_bound)
        nodes = getattr(res.extra_info, "mip_node_count", None)
        if nodes is not None and int(nodes) >= 0:
            sol.nodes = int(nodes)
        return sol

    # ------------------------------------------------------------ classic interface
    def _solve_legacy(self, name, model, xs, lb, ub, options: SolveOptions) -> Solution:
        import pyomo.environ as pyo

        opt = pyo.SolverFactory(name)
        rel, ab, tl, th = LEGACY_OPTIONS.get(name, (None, None, None, None))
        for key, val in ((rel, options.mip_rel_gap), (ab, options.mip_abs_gap),
                         (tl, options.time_limit), (th, options.threads)):
            if key is not None and val is not None:
                opt.options[key] = val
        warm = options.start is not None and _warm_start_capable(opt)
        t0 = time.perf_counter()
        try:
            res = opt.solve(model, tee=options.verbose, load_solutions=False,
                            **({"warmstart": True} if warm else {}))
        except Exception as exc:
            return Solution(Status.ERROR, message=f"{name} via Pyomo failed: {exc}",
                            solve_s=time.perf_counter() - t0)
        solve_s = time.perf_counter() - t0
        tc = str(res.solver.termination_condition)
        status = LEGACY_TERMINATION.get(tc, Status.ERROR)
        has_sol = len(res.solution) > 0
        status, message, limit = _at_limit(status, has_sol, tc)
        sol = Solution(status, message=message, solve_s=solve_s,
                       info={"termination": tc, "route": f"pyomo SolverFactory {name}"})
        if warm:
            sol.info["warm_start"] = start_report(True)
        if limit is not None:
            sol.info["limit"] = limit
        if status.has_solution:
            if not has_sol:
                return Solution(Status.ERROR, message=f"{tc} but no solution was returned",
                                solve_s=solve_s)
            model.solutions.load_from(res)
            sol.x = _values(xs, lb, ub)
            sol.objective = _objective(model)
            try:
                prob = res.problem[0] if hasattr(res.problem, "__getitem__") else res.problem
                bnd = prob.lower_bound if model.obj.sense == pyo.minimize else prob.upper_bound
                if bnd is not None and math.isfinite(float(bnd)):
                    sol.bound = float(bnd)
            except Exception:
                pass
        return sol


def set_start_values(xs, start) -> bool:
    """The start as the Pyomo variables' values (what a Pyomo warm start hands over)."""
    if start is None or len(start.x) != len(xs):
        return False
    for v, value in zip(xs, np.asarray(start.x, dtype=float).tolist()):
        v.set_value(value, skip_validation=True)
    return True


def _start_in_columns(h, cols, start) -> dict | None:
    """The Pyomo variables' start values in the standard form's column order, to HiGHS."""
    if start is None:
        return None
    from pzc.solvers.highs import set_start
    from pzc.ir import Start

    values = np.array([np.nan if v.value is None else v.value for v in cols], dtype=float)
    if np.isnan(values).any():
        return start_report(False, "a column of Pyomo's standard form has no start value")
    return set_start(h, Start(values, start.source, start.objective), len(cols))


def _warm_start_capable(opt) -> bool:
    try:
        return bool(opt.warm_start_capable())
    except Exception:
        return False


def sp_csc(A):
    import scipy.sparse as sp

    A = sp.csc_matrix(A)
    if not A.has_canonical_format:
        A.sum_duplicates()
    return A


def _objective(model) -> float:
    import pyomo.environ as pyo

    return float(pyo.value(model.obj, exception=False) or 0.0)


def _timer_total(timer, name: str):
    try:
        return float(timer.get_total_time(name))
    except Exception:
        pass
    try:  # nested under set_instance / update
        for key, t in timer.timers.items():
            if key == name:
                return float(t.total_time)
    except Exception:
        pass
    return None


def _safe_available(f) -> bool:
    try:
        return bool(f())
    except Exception:
        return False

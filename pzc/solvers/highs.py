"""Direct HiGHS back end: the IR's arrays go to ``Highs.passModel`` as they are.

The CSR matrix is passed row-wise (no conversion, no Python loop over nonzeros), the
integrality vector marks binary and integer columns, a quadratic objective goes in as the
lower triangle of the symmetrised Q. HiGHS solves MILPs and continuous convex QPs but not
mixed-integer QPs; a convex quadratic objective with integer columns (``minimize error``,
thesis eq 2.9 / 4.17) is solved exactly by outer approximation, a sequence of HiGHS MILPs
with tangent cuts (:mod:`pzc.solvers.highs_oa`, solver name "highs-oa").
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from pzc.solvers.base import (BackendRefused, SolveOptions, limit_outcome, modules_available,
                               start_report)
from pzc.ir import IRModel, Solution, Status, VarKind

if TYPE_CHECKING:  # imported where used: the CLI's parser asks the registry without it
    import scipy.sparse as sp

_ROWWISE = 2  # HiGHS MatrixFormat::kRowwise
_TRIANGULAR = 1  # HiGHS HessianFormat::kTriangular
_MIN, _MAX = 1, -1  # HiGHS ObjSense
_SOLUTION_FEASIBLE = 2  # HiGHS kSolutionStatusFeasible

# HiGHS model status name -> (pzc status, message). "LIMIT" means: FEASIBLE when HiGHS
# holds a primal feasible solution, otherwise TIME_LIMIT (kTimeLimit) or UNKNOWN
# (base.limit_outcome); the kind of limit goes to ``info["limit"]``.
LIMIT = "limit"
STATUS_TABLE: dict[str, tuple[object, str]] = {
    "kOptimal": (Status.OPTIMAL, ""),
    "kInfeasible": (Status.INFEASIBLE, "HiGHS proved the model infeasible"),
    "kTimeLimit": (LIMIT, "time limit reached"),
    "kIterationLimit": (LIMIT, "iteration limit reached"),
    "kSolutionLimit": (LIMIT, "solution limit reached"),
    "kObjectiveBound": (LIMIT, "objective bound reached"),
    "kObjectiveTarget": (LIMIT, "objective target reached"),
    "kInterrupt": (LIMIT, "solve interrupted"),
    "kHighsInterrupt": (LIMIT, "solve interrupted"),
    "kMemoryLimit": (LIMIT, "memory limit reached"),
    "kUnbounded": (Status.ERROR, "the model is unbounded (a variable bound is missing)"),
    "kUnboundedOrInfeasible": (
        Status.ERROR,
        "the model is unbounded or infeasible (HiGHS presolve could not tell which)",
    ),
    "kModelEmpty": (Status.OPTIMAL, "empty model"),
    "kNotset": (Status.ERROR, "HiGHS returned no status"),
    "kLoadError": (Status.ERROR, "HiGHS could not load the model"),
    "kModelError": (Status.ERROR, "HiGHS rejected the model"),
    "kPresolveError": (Status.ERROR, "HiGHS presolve failed"),
    "kSolveError": (Status.ERROR, "HiGHS solve failed"),
    "kPostsolveError": (Status.ERROR, "HiGHS postsolve failed"),
    "kUnknown": (Status.UNKNOWN, "HiGHS ended with an unknown status"),
}

MIQP_REFUSAL = (
    "This model has a quadratic objective (e.g. `minimize error`) and integer variables, "
    "a mixed-integer QP. Use `--backend highs` (exact outer approximation: HiGHS MILPs "
    "with tangent cuts; also --backend pyomo / cvxpy with their default solver HiGHS), "
    "`--backend osqp` (exact branch and bound over OSQP relaxations) or "
    "`--backend enumerate` (exact, short horizons); or --backend pyomo / cvxpy with "
    "--solver scip (pip install pyscipopt) or gurobi."
)


def _int32(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int32)


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def canonical_csr(A: sp.spmatrix) -> sp.csr_matrix:
    import scipy.sparse as sp

    A = sp.csr_matrix(A)
    if not A.has_canonical_format:
        A = A.copy()
        A.sum_duplicates()
    return A


def integer_bounds(ir: IRModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lb, ub, is_integer) with binary columns clipped to [0, 1]."""
    kinds = np.asarray(ir.kinds)
    lb, ub = _f64(ir.lb).copy(), _f64(ir.ub).copy()
    binary = kinds == VarKind.BINARY
    if binary.any():
        lb[binary] = np.maximum(lb[binary], 0.0)
        ub[binary] = np.minimum(ub[binary], 1.0)
    return lb, ub, kinds != VarKind.CONTINUOUS


def hessian_lower(Q: sp.spmatrix, n: int) -> sp.csc_matrix:
    """Lower triangle (column-wise) of (Q + Qᵀ)/2, which HiGHS reads as ½xᵀHx."""
    import scipy.sparse as sp

    Q = sp.csr_matrix(Q)
    H = sp.tril((Q + Q.T) * 0.5, format="csc")
    H.eliminate_zeros()
    H.sum_duplicates()
    H.sort_indices()
    return sp.csc_matrix(H, shape=(n, n))


_COLWISE = 1  # HiGHS MatrixFormat::kColwise


def pass_arrays(h, A, row_lo, row_hi, c, c0: float, lb, ub, is_int, maximize: bool,
                H: sp.csc_matrix | None = None, name: str = "model") -> None:
    """Load ``row_lo <= A x <= row_hi`` (A CSR or CSC, canonical) into a ``highspy.Highs``
    in one call; H is the lower triangle of the Hessian (objective ½xᵀHx)."""
    import highspy
    import scipy.sparse as sp

    m, n = A.shape
    fmt = _COLWISE if sp.isspmatrix_csc(A) or getattr(A, "format", "") == "csc" else _ROWWISE
    is_int = np.asarray(is_int, dtype=bool)
    integrality = _int32(is_int)  # always length n: HiGHS reads n entries from it
    sense = _MAX if maximize else _MIN
    c = _f64(c) if np.size(c) else np.zeros(n)
    args_a = (_f64(row_lo), _f64(row_hi), _int32(A.indptr), _int32(A.indices), _f64(A.data))
    if H is not None and H.nnz:
        status = h.passModel(
            n, m, int(A.nnz), int(H.nnz), fmt, _TRIANGULAR, sense, float(c0),
            c, _f64(lb), _f64(ub), *args_a,
            _int32(H.indptr), _int32(H.indices), _f64(H.data), integrality,
        )
    else:
        status = h.passModel(
            n, m, int(A.nnz), fmt, sense, float(c0), c, _f64(lb), _f64(ub), *args_a, integrality
        )
    if status == highspy.HighsStatus.kError:
        raise ValueError(f"HiGHS rejected the model {name!r} when loading it")


def pass_ir(h, ir: IRModel) -> None:
    """Load the IR into a ``highspy.Highs`` object in one call (HiGHS status checked)."""
    lb, ub, is_int = integer_bounds(ir)
    H = hessian_lower(ir.Q, ir.n_vars) if ir.is_quadratic else None
    pass_arrays(h, canonical_csr(ir.A), ir.row_lo, ir.row_hi, ir.c, ir.c0, lb, ub, is_int,
                ir.sense == "max", H, ir.name)


def new_highs(verbose: bool = False):
    """A ``highspy.Highs`` whose output is off unless ``verbose`` (banner kept off fd 1)."""
    import highspy

    from pzc.solvers.quiet import absorb_highs_banner

    if not verbose:
        absorb_highs_banner()
    h = highspy.Highs()
    h.setOptionValue("output_flag", bool(verbose))
    return h


def set_options(h, options: SolveOptions) -> None:
    if options.time_limit is not None:
        h.setOptionValue("time_limit", float(options.time_limit))
    h.setOptionValue("mip_rel_gap", float(options.mip_rel_gap))
    h.setOptionValue("mip_abs_gap", float(options.mip_abs_gap))
    if options.threads is not None:
        h.setOptionValue("threads", int(options.threads))
    for key, value in options.highs_options:
        h.setOptionValue(key, value)


class HighsBackend:
    name = "highs"
    description = "direct HiGHS through highspy (MILP, continuous QP; MIQP by outer approximation)"
    capabilities = frozenset({"integer", "quadratic", "exact", "start"})
    requires = ("highspy",)
    default_solver = "highs"

    def available(self) -> bool:
        return modules_available(self.requires)

    def solve(self, ir: IRModel, task=None, options: SolveOptions = SolveOptions()) -> Solution:
        if options.solver not in (None, "highs"):
            from pzc.solvers.base import BackendUnavailable

            raise BackendUnavailable(
                f"the highs back end only runs HiGHS, not {options.solver!r}; "
                "use --backend pyomo or cvxpy to pick another solver"
            )
        if ir.is_quadratic and ir.is_mip:  # no MIQP in HiGHS: outer approximation
            from pzc.solvers.highs_oa import solve_oa

            return solve_oa(ir, task, options)
        t0 = time.perf_counter()
        h = new_highs(options.verbose)
        set_options(h, options)
        pass_ir(h, ir)
        started = set_start(h, options.start, ir.n_vars)
        t1 = time.perf_counter()
        h.run()
        t2 = time.perf_counter()
        empty_ok = ir.max_violation(np.zeros(ir.n_vars)) == 0.0 if ir.n_vars == 0 else True
        sol = read_solution(h, ir.is_mip, ir.n_vars, float(ir.c0), empty_ok,
                            build_s=t1 - t0, solve_s=t2 - t1)
        if started is not None:
            sol.info["warm_start"] = started
        return sol


def set_start(h, start, n_vars: int) -> dict | None:
    """Hand a starting solution (values of every column, in the loaded model's column
    order) to HiGHS (``setSolution``); None without one, else the back end's report."""
    if start is None:
        return None
    import highspy

    x = _f64(start.x)
    if x.size != n_vars:
        return start_report(False, f"the start has {x.size} values for {n_vars} columns")
    status = h.setSolution(n_vars, np.arange(n_vars, dtype=np.int32), x)
    if status == highspy.HighsStatus.kError:
        return start_report(False, "HiGHS rejected the start (setSolution)")
    return start_report(True)


def read_solution(h, is_mip: bool, n_vars: int, c0: float, empty_feasible: bool,
                  build_s: float, solve_s: float) -> Solution:
    """A Solution from a ``Highs`` object after ``run()``, statuses by STATUS_TABLE."""
    model_status = h.getModelStatus()
    key = model_status.name
    status, message = STATUS_TABLE.get(key, (Status.ERROR, f"unmapped HiGHS status {key}"))
    info = h.getInfo()
    has_primal = int(info.primal_solution_status) == _SOLUTION_FEASIBLE
    limit = None
    if status == LIMIT:
        limit = "time" if key == "kTimeLimit" else "other"
        status, message = limit_outcome(has_primal, limit == "time", message)
    if key == "kModelEmpty":
        # no columns: feasible iff every row admits 0
        status = Status.OPTIMAL if empty_feasible else Status.INFEASIBLE
    sol = Solution(
        status=status, solver="highs", message=message, build_s=build_s, solve_s=solve_s,
        info={"model_status": h.modelStatusToString(model_status)},
    )
    if limit is not None:
        sol.info["limit"] = limit
    if status.has_solution:
        if n_vars:
            sol.x = np.asarray(h.getSolution().col_value, dtype=float)
            sol.objective = float(info.objective_function_value)
        else:
            sol.x = np.zeros(0)
            sol.objective = c0
    if is_mip:
        bound = float(info.mip_dual_bound)
        sol.bound = bound if np.isfinite(bound) else None
        sol.nodes = int(info.mip_node_count)
        sol.info["mip_gap"] = float(info.mip_gap)
    elif status == Status.OPTIMAL:
        sol.bound = sol.objective
    return sol

"""An exact branch and bound over OSQP relaxations, for quadratic objectives with
integer variables (``minimize error``, thesis eq 2.9 with weights / eq 4.17), which
HiGHS cannot solve.

Accepts: a scaled IR with a convex quadratic objective ½xᵀQx + cᵀx + c0 (Q positive
semidefinite, as the ``error-objective`` pass writes it), linear rows, binary/integer
columns; and a finite-state :class:`~pzc.task.switched.SwitchedTask` (fixed levels:
on-off or thesis Case 1), which the incumbent heuristics and the exact evaluation of a
leaf use. The IR comes from the caller: this module never lowers a task. Which lowering
relaxes best is :func:`edge_flow_pays` (the caller lowers with edge flow when it says so).

Produces: a :class:`~pzc.ir.Solution` with ``levels`` and ``objective`` / ``bound`` in
physical units (x is None: the answer is a level sequence). OPTIMAL only when the tree
is closed (every node pruned or solved), INFEASIBLE when it closed without an incumbent
and every infeasible node was proved so, FEASIBLE with ``info["gap"]`` when a node or
time limit stopped it with an incumbent, else ERROR.

Relaxation. Integer columns are relaxed to their bounds ([0, 1] for binaries) and the
column bounds become rows of one OSQP problem, ``l <= [A; I] x <= u``. OSQP is set up
once; a node only changes the bound rows of the columns branched on
(``update(l=..., u=...)``), so the KKT factorisation is reused, and each child is
warm-started from its parent's primal and dual solution (``warm_start(x, y)``).
Polishing is on (an active-set refinement: solutions exact to ~1e-10 when it succeeds).

The node bound -- why pruning is safe although OSQP is approximate. The relaxation's
objective value at OSQP's x is not a lower bound (x may be slightly infeasible). pzc
uses the Lagrangian dual instead, which is a valid lower bound for *any* multipliers:
take OSQP's y on the linear rows (projected to the sign a one-sided row allows), and
put the whole dual residual on the bound rows, y_b = -(Q x + c + Aᵀ y). Then x exactly
minimises the Lagrangian (it is stationary and the Lagrangian is convex), so

    g = c0 - ½ xᵀQx - h_[row_lo, row_hi](y) - h_[lb, ub](y_b),   h(y) = sum max(y,0)·hi + min(y,0)·lo

is <= every feasible objective value of the node (weak duality). When OSQP converged
this is the relaxation's optimum to ~1e-10; when it did not, g is merely weaker. The
only other error is floating-point rounding in g itself, covered by subtracting a
margin of 1e-12 times the sum of the magnitudes of its terms (``ROUNDING_MARGIN``).
A node is pruned when g >= incumbent - max(mip_abs_gap, mip_rel_gap·|incumbent|)
(SolveOptions, 1e-10 / 1e-9 by default: the answer is optimal to 1e-9 relative).
A column with an infinite bound and a nonzero residual would make g = -inf; there (the
free state columns of ``sparse-dynamics``; the default condensed dynamics has none)
the node bound falls back to the relaxation's value at OSQP's polished x minus a margin
for OSQP's tolerance, ``MARGIN_FALLBACK`` (1e-6) times (1 + |value|) in scaled
objective units (the objective is scaled to ~1) -- safe when OSQP converged to its
eps (1e-6) or polished, not a proof; such nodes are counted in
``info["margin_bounds"]``.
Infeasible nodes are pruned when OSQP's certificate is verified exactly the same way
(Farkas: with y_b = -Aᵀy the support h(y, y_b) < 0); an unverified report of
infeasibility is pruned too but counted (``info["unverified_infeasible"]``), and the
status is then at most FEASIBLE.

Search. Depth-first dives (the child on the side the fractional value rounds to
first, the sibling into a heap) alternate with best-bound selection (the open node of
least parent bound) after each prune: a good incumbent early, a closing bound later.
Branching on the most fractional integer column. Incumbents: at the root and at every
node the relaxed level indicators z are rounded to a legal sequence (per-step argmax
and the legal path maximising sum_k z[k, l_k], a Viterbi over the automaton),
improved by a best-improvement local search over legal one-step changes, evaluated
exactly on the linear map (:class:`~pzc.solvers.final_error.FinalError`, the rule
the enumerate back end uses for the boxes). A node whose relaxed z are integral is a
leaf candidate: its sequence is evaluated exactly, and the node is closed when that
value is within the tolerance of its bound (else it is branched on as usual).

Feasibility first. The rows are linear, so before branching HiGHS (when installed)
decides whether any integral point exists, as a MILP with a zero objective (at most
``FEASIBILITY_S``): without an incumbent nothing prunes by bound, and a task that is
infeasible only through integrality (a box met by fractional pulses under a charge
limit) would otherwise be enumerated to the bottom. INFEASIBLE from it is returned as
such; a feasible point becomes the first incumbent (``info["feasibility"]``).

Relaxation choice: the IR it is given. For several levels with a charge limit an
edge-flow lowering relaxes much tighter (its charge row is over exact transition flows;
measured in :func:`edge_flow_pays`), so the caller that needs the branch and bound
lowers the task that way (``pzc.pipeline``); ``info["relaxation"]`` says which IR was used.

Limits: ``SolveOptions.node_limit`` (default ``NODE_LIMIT``) and ``time_limit``.
"""
from __future__ import annotations

import heapq
import itertools
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Optional

import numpy as np
import scipy.sparse as sp

from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.ir import Solution, Status, VarKind


if TYPE_CHECKING:
    from pzc.ir import IRModel
    from pzc.task.switched import SwitchedTask

NODE_LIMIT = 100_000  # ~2-3 minutes on the tasks of benchmarks/osqp_bnb.py
FEASIBILITY_S = 5.0  # time limit of the HiGHS feasibility MILP before branching
INT_TOL = 1e-6  # a relaxed integer column within this of an integer counts as integral
ROUNDING_MARGIN = 1e-12  # relative floating-point margin subtracted from each node bound
MARGIN_FALLBACK = 1e-6  # unbounded columns only: bound = relaxed value - 1e-6 (1 + |value|)
EPS = 1e-6  # OSQP eps_abs / eps_rel (polishing refines further)
MAX_ITER = 1000  # a node that hits it still has a valid (weaker) bound (measured: faster)


@dataclass(order=True)
class _Node:
    bound: float
    order: int
    lb: np.ndarray = field(compare=False)  # bounds of the integer columns at this node
    ub: np.ndarray = field(compare=False)
    warm: Optional[tuple] = field(compare=False, default=None)  # parent's (x, y), float32
    depth: int = field(compare=False, default=0)


class _Relaxation:
    """One persistent OSQP problem; ``solve(lb, ub, warm)`` gives (bound, x, y, state)
    with state "ok", "infeasible" (proved), "unverified" (reported only) or "failed"."""

    def __init__(self, ir: "IRModel", eps: float, max_iter: int):
        import osqp

        from pzc.solvers.highs import integer_bounds

        self.n, self.m = ir.n_vars, ir.n_rows
        self.lb, self.ub, is_int = integer_bounds(ir)
        self.int_cols = np.flatnonzero(is_int)
        Q = sp.csr_matrix(ir.Q) if ir.Q is not None else sp.csr_matrix((self.n, self.n))
        self.Q = sp.csr_matrix((Q + Q.T) * 0.5)
        self.c, self.c0 = np.asarray(ir.c, float), float(ir.c0)
        self.A = sp.csr_matrix(ir.A)
        self.AT = sp.csr_matrix(self.A.T)
        self.row_lo, self.row_hi = np.asarray(ir.row_lo, float), np.asarray(ir.row_hi, float)
        A_os = sp.vstack([self.A, sp.identity(self.n, format="csr")], format="csc")
        self.l = np.concatenate([self.row_lo, self.lb])
        self.u = np.concatenate([self.row_hi, self.ub])
        self.solver = osqp.OSQP()
        self.solver.setup(sp.triu(self.Q, format="csc"), self.c.copy(), A_os, self.l.copy(),
                          self.u.copy(), verbose=False, eps_abs=eps, eps_rel=eps,
                          eps_prim_inf=1e-9, eps_dual_inf=1e-9, max_iter=max_iter,
                          warm_starting=True, polishing=True, polish_refine_iter=5)
        self.solves, self.admm_iterations, self.margin_bounds = 0, 0, 0

    def solve(self, lb_int: np.ndarray, ub_int: np.ndarray, warm):
        lb, ub = self.lb.copy(), self.ub.copy()
        lb[self.int_cols], ub[self.int_cols] = lb_int, ub_int
        self.l[self.m:], self.u[self.m:] = lb, ub
        self.solver.update(l=self.l, u=self.u)
        if warm is not None:
            self.solver.warm_start(x=warm[0].astype(float), y=warm[1].astype(float))
        res = self.solver.solve(raise_error=False)
        self.solves += 1
        self.admm_iterations += int(res.info.iter)
        status = str(res.info.status)
        if "primal infeasible" in status:
            proved = self._certifies_infeasible(res.prim_inf_cert, lb, ub)
            return np.inf, None, None, "infeasible" if proved else "unverified"
        x, y = res.x, res.y
        if x is None or y is None or not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            return -np.inf, None, None, "failed"
        return self.lagrangian_bound(x, y, lb, ub), x, y, "ok"

    @staticmethod
    def _support(y: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[float, float]:
        """h(y) = sum max(y,0)·hi + min(y,0)·lo and the sum of magnitudes of its terms
        (inf where y pushes against an infinite side)."""
        pos, neg = y > 0, y < 0
        terms = np.zeros_like(y)
        terms[pos] = y[pos] * hi[pos]
        terms[neg] = y[neg] * lo[neg]
        return float(np.sum(terms)), float(np.sum(np.abs(terms)))

    def _project(self, y_rows: np.ndarray) -> np.ndarray:
        """Multipliers of the linear rows with the sign their finite sides allow."""
        y = y_rows.copy()
        y[(y > 0) & ~np.isfinite(self.row_hi)] = 0.0
        y[(y < 0) & ~np.isfinite(self.row_lo)] = 0.0
        return y

    def lagrangian_bound(self, x: np.ndarray, y: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> float:
        """The weak-duality bound g of the module docstring (minus the rounding margin)."""
        y_rows = self._project(y[:self.m])
        Qx = self.Q @ x
        y_b = -(Qx + self.c + self.AT @ y_rows)
        h_rows, mag_rows = self._support(y_rows, self.row_lo, self.row_hi)
        h_b, mag_b = self._support(y_b, lb, ub)
        quad = 0.5 * float(x @ Qx)
        g = self.c0 - quad - h_rows - h_b
        if not np.isfinite(g):  # a residual on an unbounded column: the margin fallback
            self.margin_bounds += 1
            value = self.c0 + quad + float(self.c @ x)
            return value - MARGIN_FALLBACK * (1.0 + abs(value))
        return g - ROUNDING_MARGIN * (abs(self.c0) + abs(quad) + mag_rows + mag_b)

    def _certifies_infeasible(self, cert, lb: np.ndarray, ub: np.ndarray) -> bool:
        """Farkas: y on the rows, y_b = -Aᵀy on the bounds, support h(y) + h(y_b) < 0."""
        if cert is None or not np.all(np.isfinite(cert)):
            return False
        y_rows = self._project(np.asarray(cert[:self.m], float))
        y_b = -(self.AT @ y_rows)
        h_rows, mag_rows = self._support(y_rows, self.row_lo, self.row_hi)
        h_b, mag_b = self._support(y_b, lb, ub)
        h = h_rows + h_b
        return bool(np.isfinite(h) and h < -1e-9 * max(mag_rows + mag_b, 1e-300))


class _Incumbents:
    """Level sequences from relaxed indicators, evaluated exactly (scaled objective)."""

    def __init__(self, task: "SwitchedTask", z_block, col_scale: np.ndarray, obj_scale: float):
        from pzc.solvers.final_error import FinalError

        self.task = task
        self.et = FinalError(task)
        self.z, self.col_scale, self.obj_scale = z_block, col_scale, obj_scale
        self.best_value, self.best_seq, self.found = np.inf, None, 0
        self.seen: set = set()  # roundings already improved (nodes of one dive share them)
        self.moves = None  # legal neighbourhood of a sequence, built on first use

    def indicators(self, x: np.ndarray) -> np.ndarray:
        return (x * self.col_scale)[self.z.slice].reshape(self.z.shape)

    def offer(self, x: np.ndarray) -> float:
        """Round the relaxed point to legal sequences, improve them, keep the best;
        returns the exact value of the per-step argmax rounding (inf when infeasible)."""
        Z = self.indicators(x)
        rounded = np.argmax(Z, axis=1)
        prev = np.concatenate([[self.et.init], rounded[:-1]])
        if np.all(np.isfinite(self.et.legal_cost[prev, rounded])):
            cands = rounded[None, :]  # legal already: the Viterbi path would be the same
        else:
            cands = np.stack([rounded, self.viterbi(Z)])
        vals = self.values(cands)
        for seq in cands[np.isfinite(vals)]:
            key = seq.astype(np.int16).tobytes()
            if key not in self.seen:
                self.seen.add(key)
                self._consider(self.descend(seq))
        return float(vals[0])

    def values(self, seqs: np.ndarray) -> np.ndarray:
        """Scaled objective of each sequence, inf when infeasible."""
        et = self.et
        err = et.error(et.signals(seqs)) / self.obj_scale
        return np.where(et.feasible(seqs), err, np.inf)

    def _consider(self, seq: np.ndarray) -> None:
        v = float(self.values(seq[None, :])[0])
        if v < self.best_value:
            seq, v = self.descend_segments(seq, v)
            self.best_value, self.best_seq = v, seq.copy()
            self.found += 1

    def descend_segments(self, seq: np.ndarray, val: float, rounds: int = 100):
        """A new incumbent, improved by best-improvement local search over the legal
        neighbourhood of the osqp penalty method's repair (one or two steps changed, a
        segment or two adjacent segments set to levels: ``PenaltyProblem.moves``)."""
        if self.moves is None:
            from pzc.solvers.penalty import PenaltyProblem

            self.moves = PenaltyProblem(self.task).moves
        best = seq.copy()
        for _ in range(rounds):
            M = self.moves(best)
            if not M.shape[0]:
                break
            v = self.values(M)
            j = int(np.argmin(v))
            if not v[j] < val * (1 - 1e-12) - 1e-300:
                break
            best, val = M[j].copy(), float(v[j])
        return best, val

    def viterbi(self, Z: np.ndarray) -> np.ndarray:
        """The legal sequence maximising sum_k Z[k, l_k] (charge limit not enforced)."""
        from pzc.solvers.penalty import best_path

        return best_path(np.where(np.isfinite(self.et.legal_cost), 0.0, -np.inf), self.et.init, Z)

    def descend(self, seq: np.ndarray, rounds: int = 50) -> np.ndarray:
        """Best-improvement local search over sequences differing in one step."""
        N, L = len(seq), self.et.L
        best, val = seq.copy(), float(self.values(seq[None, :])[0])
        for _ in range(rounds):
            M = np.repeat(best[None, :], N * L, axis=0)
            M[np.arange(N * L), np.repeat(np.arange(N), L)] = np.tile(np.arange(L), N)
            v = self.values(M)
            j = int(np.argmin(v))
            if not v[j] < val * (1 - 1e-12) - 1e-300:
                break
            best, val = M[j].copy(), float(v[j])
        return best


def solve_error_task(ir: Optional["IRModel"], task: "SwitchedTask", options: SolveOptions) -> Solution:
    """The osqp back end's entry for ``minimize error`` (a quadratic objective with
    binaries): this exact branch and bound instead of the penalty heuristic, which is
    for linear objectives. It relaxes the IR it is given (``info["relaxation"]``: "the
    given IR"; a caller that lowered with edge flow for it says so there)."""
    if options.solver not in (None, "bnb"):
        raise BackendRefused(f"minimize error runs the osqp back end's exact branch and bound "
                             f"(solver 'bnb'); the penalty method {options.solver!r} is for "
                             "linear objectives")
    if ir is None or not task.is_finite_state:
        raise BackendRefused(f"the osqp branch and bound for minimize error relaxes the MILP of "
                             f"a circuit with fixed levels; task {task.name!r} came without one. "
                             "Use --backend enumerate")
    sol = solve_bnb(ir, task, options)
    sol.info["relaxation"] = "the given IR"
    return sol


def edge_flow_pays(task) -> bool:
    """Several levels and a charge limit: the edge-flow relaxation (whose charge row is
    over exact transition flows) prunes far earlier than pairwise exclusion. Measured on
    examples/error.pzs ``recovery`` (4 levels, 1 charging): 267 nodes / 2 s against
    13,206 nodes / > 85 s; on the benchmark's three-level tasks with a limit 1.5-2.3x
    faster; without a limit, and on two levels (settle_box: 35 vs 261 nodes), pairwise
    is better."""
    return task.is_finite_state and len(task.modes) > 2 and task.charge_limit is not None


def solve_bnb(ir: "IRModel", task: "SwitchedTask", options: SolveOptions,
              eps: float = EPS, max_iter: int = MAX_ITER, feasibility_check: bool = True) -> Solution:
    """Exact branch and bound; see the module docstring. ``ir`` must declare the level
    indicators as its one-hot columns (``ir.structure.one_hot``, the ``level-indicators``
    pass)."""
    if np.any(np.asarray(ir.kinds) == VarKind.INTEGER):
        raise BackendRefused("the osqp branch and bound handles binary columns only")
    if ir.structure.one_hot is None:
        raise BackendRefused("the osqp branch and bound needs an IR that declares its level "
                             "indicators (IRModel.structure.one_hot, the level-indicators pass)")
    t0 = time.perf_counter()
    scaling = ir.scaling
    col = scaling.col_scale if scaling is not None else np.ones(ir.n_vars)
    obj_scale = scaling.obj_scale if scaling is not None else 1.0
    rel = _Relaxation(ir, eps, max_iter)
    inc = _Incumbents(task, ir.structure.one_hot, col, obj_scale)
    node_limit = options.node_limit or NODE_LIMIT
    stats = {"nodes": 0, "pruned_bound": 0, "pruned_infeasible": 0, "unverified_infeasible": 0,
             "failed": 0, "leaves": 0, "max_depth": 0}
    feasibility = _feasibility_milp(ir, inc, options) if feasibility_check else "not run"
    stats["feasibility"] = feasibility
    if feasibility.startswith("infeasible"):
        return Solution(Status.INFEASIBLE, nodes=0, info=stats, solver="bnb",
                        solve_s=time.perf_counter() - t0,
                        message="no legal sequence meets the final boxes and the charge limit "
                        "(proved by HiGHS on the linear rows, before any branching)")
    counter = itertools.count()
    root = _Node(-np.inf, next(counter), rel.lb[rel.int_cols].copy(), rel.ub[rel.int_cols].copy())
    heap: list[_Node] = []
    node: Optional[_Node] = root
    stopped = ""

    def tol_abs() -> float:
        return max(options.mip_abs_gap, options.mip_rel_gap * abs(inc.best_value)) \
            if np.isfinite(inc.best_value) else 0.0

    while node is not None:
        if stats["nodes"] >= node_limit:
            stopped = f"node limit {node_limit} reached"
            heap.append(node)
            break
        if options.time_limit is not None and time.perf_counter() - t0 > options.time_limit:
            stopped = "time limit reached"
            heap.append(node)
            break
        stats["nodes"] += 1
        stats["max_depth"] = max(stats["max_depth"], node.depth)
        node = _expand(node, rel, inc, heap, counter, stats, tol_abs)
        if node is None:  # dive ended: best-bound selection
            while heap:
                cand = heapq.heappop(heap)
                if cand.bound < inc.best_value - tol_abs():
                    node = cand
                    break
                stats["pruned_bound"] += 1
    return _solution(task, inc, heap, stopped, stats, rel, obj_scale, time.perf_counter() - t0)


def _feasibility_milp(ir: "IRModel", inc: _Incumbents, options: SolveOptions) -> str:
    """Is any integral point feasible at all? The rows are linear, so HiGHS decides it
    as a MILP with a zero objective (when highspy is installed; at most FEASIBILITY_S).
    Without an incumbent nothing prunes by bound, and a tree that is infeasible only
    through the integrality (e.g. a box met by fractional pulses under `limit charges`)
    would be enumerated to the bottom. A feasible point found is offered as the first
    incumbent. Returns "infeasible (highs)", "feasible (highs)" or why it was skipped."""
    from dataclasses import replace

    from pzc.solvers.base import modules_available

    if not modules_available(("highspy",)):
        return "skipped: highspy not installed"
    from pzc.solvers.highs import HighsBackend

    limit = FEASIBILITY_S if options.time_limit is None else min(FEASIBILITY_S, options.time_limit / 4)
    linear = replace(ir, Q=None, c=np.zeros(ir.n_vars), c0=0.0)
    sol = HighsBackend().solve(linear, None, SolveOptions(time_limit=limit))
    if sol.status == Status.INFEASIBLE:
        return "infeasible (highs)"
    if sol.status.has_solution and sol.x is not None:
        inc.offer(np.asarray(sol.x, float))
        return "feasible (highs)"
    return f"undecided (highs: {sol.status.value})"


def _expand(node: _Node, rel: _Relaxation, inc: _Incumbents, heap: list, counter, stats,
            tol_abs) -> Optional[_Node]:
    """Solve one node; push the sibling, return the child to dive into (or None)."""
    bound, x, y, state = rel.solve(node.lb, node.ub, node.warm)
    if state in ("infeasible", "unverified"):
        stats["pruned_infeasible" if state == "infeasible" else "unverified_infeasible"] += 1
        return None
    bound = max(bound, node.bound)  # a child's bound is at least its parent's
    if bound >= inc.best_value - tol_abs():
        stats["pruned_bound"] += 1
        return None
    if state == "failed":
        stats["failed"] += 1
        x = node.warm[0].astype(float) if node.warm is not None else np.clip(0.5, rel.lb, rel.ub)
    inc.offer(x)
    free = node.lb < node.ub
    xi = x[rel.int_cols]
    frac = np.where(free, np.abs(xi - np.round(xi)), -1.0)
    j = int(np.argmax(frac))
    if frac[j] <= INT_TOL:
        stats["leaves"] += 1
    # the rounding just offered lies in this node, so an integral node whose rounding
    # is within the tolerance of the bound is closed by the same rule as a prune
    if bound >= inc.best_value - tol_abs() or not np.any(free):
        return None
    warm = (x.astype(np.float32), y.astype(np.float32)) if y is not None else node.warm
    down_ub, up_lb = node.ub.copy(), node.lb.copy()
    down_ub[j], up_lb[j] = 0.0, 1.0  # binary columns (integers are refused)
    down = _Node(bound, next(counter), node.lb.copy(), down_ub, warm, node.depth + 1)
    up = _Node(bound, next(counter), up_lb, node.ub.copy(), warm, node.depth + 1)
    first, second = (up, down) if xi[j] >= 0.5 else (down, up)
    heapq.heappush(heap, second)
    return first


def _solution(task, inc: _Incumbents, heap: list, stopped: str, stats: dict, rel: _Relaxation,
              obj_scale: float, elapsed: float) -> Solution:
    open_bound = min((n.bound for n in heap), default=np.inf)
    info = dict(stats, qp_solves=rel.solves, admm_iterations=rel.admm_iterations,
                margin_bounds=rel.margin_bounds,
                incumbents=inc.found, method="branch and bound over OSQP relaxations")
    best = inc.best_value
    if inc.best_seq is None:
        if stopped:  # a limit, not a failure: nothing found yet, nothing proved
            status = Status.TIME_LIMIT if stopped.startswith("time") else Status.UNKNOWN
            return Solution(status, message=f"{stopped} before a feasible sequence was found",
                            nodes=stats["nodes"], info=info, solver="bnb", solve_s=elapsed)
        if stats["unverified_infeasible"] or stats["failed"]:
            return Solution(Status.ERROR, nodes=stats["nodes"], info=info, solver="bnb", solve_s=elapsed,
                            message="no feasible sequence found, but OSQP's infeasibility reports "
                            "were not all verified; --backend enumerate decides it")
        return Solution(Status.INFEASIBLE, nodes=stats["nodes"], info=info, solver="bnb", solve_s=elapsed,
                        message="branch and bound closed the tree: no legal sequence ends inside "
                        "the final boxes")
    bound = min(open_bound, best) if stopped else best
    gap = (best - bound) / max(abs(best), 1e-300) if np.isfinite(bound) else np.inf
    info["gap"] = float(gap)
    status, message = Status.OPTIMAL, "branch and bound closed the tree"
    if rel.margin_bounds:
        message += (f" ({rel.margin_bounds} node bounds from the relaxed value minus the "
                    "OSQP-tolerance margin: unbounded columns)")
    if stopped:
        info["limit"] = "time" if stopped.startswith("time") else "other"
    if stopped or stats["unverified_infeasible"]:
        status = Status.FEASIBLE
        message = stopped or (f"closed, but {stats['unverified_infeasible']} infeasibility "
                              "reports of OSQP could not be verified (unbounded columns?)")
    return Solution(status, objective=float(inc.et.sequence_error(inc.best_seq)),
                    bound=float(bound * obj_scale) if np.isfinite(bound) else None,
                    nodes=stats["nodes"], levels=inc.best_seq.astype(int), info=info,
                    message=message, solver="bnb", solve_s=elapsed)

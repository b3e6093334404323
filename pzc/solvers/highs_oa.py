"""Outer approximation on HiGHS for a convex quadratic objective with integer columns
(``minimize error``, thesis eq 2.9 with weights / eq 4.17), which HiGHS cannot take as
a mixed-integer QP.

Accepts: a (scaled) IR ``min c0 + c·x + ½xᵀQx`` with Q positive semidefinite (or
``max`` with Q negative semidefinite), linear rows, binary/integer columns; optionally
the :class:`~pzc.task.switched.SwitchedTask`, whose exact sequence evaluation
(:class:`~pzc.solvers.final_error.FinalError`) then gives the upper bound.

The objective of ``minimize error`` is f = sum_i w_i (s_i - t_i)² of the final signals
s = F x + f0 (``error-objective`` pass), i.e. f(x) = c0 + c·x + ½xᵀQx with
Q = 2 F_wᵀ W F_w of rank r <= the number of weighted final lines. Tangents of f over x
cancel: their terms are of the size of the free-response error while the optimum can be
1e-8 of it (examples/sensing.pzs `single`; HiGHS's bound then went above a feasible
value). So f is factored (:mod:`pzc.solvers.oa_residuals`) into residuals,
f = f* + c_perp·x + sum_j kappa_j rho_j² with rho_j = (u_j·x + a_j)/d_j the (rotated,
weighted, |rho_j| <= 1) final residuals, and the cuts are written in rho:

    min  c_perp·x + sum_j kappa_j η_j
    s.t. the IR's rows and integrality,
         u_j·x - d_j rho_j = -a_j                    (r equality rows),
         η_j >= 2 r̂ rho_j - r̂²   for every cut point r̂ of residual j.

Each tangent lies below rho_j² everywhere, so the MILP's bound plus f* is a lower bound
LB of the MIQP (HiGHS's tolerances only relax the MILP: still a bound); each MILP
solution is feasible, so f there is an upper bound UB, exact from the level sequence
when the task is given (FinalError, the rule enumerate uses). The cuts are separable
(one epigraph per residual), so a ladder of tangents at 0 and ±2^(-k/2) down to
LADDER_FLOOR, set before any round, underestimates each rho_j² by at most 3 %; every
round adds the tangents at the residuals of the MILP's incumbent and of the improving
solutions HiGHS saved (``addRow`` on one persistent ``Highs``) and passes the best point
as a MIP start (Duran-Grossmann outer approximation, exact for a convex objective).

Stop: UB - LB <= max(OA_REL_GAP·|UB|, floor) -> OPTIMAL, the floor being OA_ABS_GAP or
ABS_ULPS ulps of the cancelling terms' size (f(0) and the squared offsets a_j: below
that no evaluation of f distinguishes two points); the MILP proved no point feasible ->
INFEASIBLE. The answer is decided by a deterministic budget: MAX_ROUNDS MILPs and
NODE_BUDGET branch-and-bound nodes in all (``SolveOptions.node_limit`` overrides it,
at most NODES_PER_ROUND in one round); when it cuts the search short the result is
FEASIBLE with ``info["gap"]`` and ``info["limit"]`` ("nodes", "rounds"). A wall-clock
``time_limit`` is only a safety net (``info["limit"] = "time"``, said in the message).
LB above UB by more than the tolerance (``bound_contradicted``) -> FEASIBLE without a
bound. HiGHS's row tolerance is absolute (1e-9 in rho² units), so when the gap stalls
at it (no new cut point) the columns η_j = σ·η'_j are rescaled with σ a power of two
2^-6 below the incumbent's sum of rho_j² (``rescale``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

import numpy as np
import scipy.sparse as sp

from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.ir import Solution, Status, VarKind

if TYPE_CHECKING:
    from pzc.ir import IRModel

OA_REL_GAP = 1e-9  # the stopping test UB - LB <= max(1e-9 |UB|, floor)
OA_ABS_GAP = 1e-12
#: the floor's share of the cancelling terms: 64 ulps of f(0) (a sum of N·L products)
ABS_ULPS = 64
MAX_ROUNDS = 200  # MILPs; the measured tasks close in <= ~20
#: branch-and-bound nodes over all rounds, and in one round. Decides the answer when
#: the MILP cannot close (examples/sensing.pzs `single`: its LP relaxation reaches the
#: target at every node until nearly every step is fixed, docs/sensing.md)
NODE_BUDGET = 20000
NODES_PER_ROUND = 20000
MAX_CUTS_PER_ROUND = 10  # incumbent + saved improving solutions
LADDER_FLOOR = 2.0 ** -40  # the smallest |r̂| of the initial ladder (|rho| <= 1)
CUT_P_MAX = 2.0 ** 6  # the largest cut point in the model, in units of tau_j
# a cut row violated by 1e-6 (HiGHS's default MIP tolerance) would lower η by far more
# than the 1e-9 relative gap test allows. Not tighter: with mip_feasibility_tolerance
# 1e-10 and a MIP start, HiGHS 1.16 closed examples/error.pzs `recovery` at the start's
# value (7.77 instead of 0.103 with a feasible point of all rows); 1e-9 is right there.
TOLERANCES = (("mip_feasibility_tolerance", 1e-9), ("primal_feasibility_tolerance", 1e-9),
              ("mip_rel_gap", 1e-11), ("mip_abs_gap", 1e-13))
CONVEXITY_CHECK_MAX = 3000  # columns of Q's support checked by a dense eigendecomposition
METHOD = ("outer approximation: HiGHS MILPs with tangent cuts of the squared residuals "
          "(rho_j = final residuals)")


@dataclass(frozen=True)
class Quadratic:
    """f(x) = c0 + c·x + ½xᵀQx (Q symmetric, f convex), the minimised objective."""

    Q: sp.csr_matrix
    c: np.ndarray
    c0: float

    @classmethod
    def of(cls, ir: "IRModel") -> "Quadratic":
        """The IR's objective as a minimisation (max f = -min -f)."""
        Q = sp.csr_matrix(ir.Q) if ir.Q is not None else sp.csr_matrix((ir.n_vars, ir.n_vars))
        Q = sp.csr_matrix((Q + Q.T) * 0.5)
        sign = -1.0 if ir.sense == "max" else 1.0
        return cls(sign * Q, sign * np.asarray(ir.c, float), sign * float(ir.c0))

    def value(self, x: np.ndarray) -> float:
        return self.c0 + float(self.c @ x) + 0.5 * float(x @ (self.Q @ x))

    def tangent(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        """(g, b) with f(y) >= g·y + b for all y, equality at y = x (f convex)."""
        g = np.asarray(self.Q @ x).ravel() + self.c
        return g, self.value(x) - float(g @ x)


def check_convex(ir: "IRModel", f: Quadratic) -> None:
    """Refuse a non-convex objective (tangents would cut off feasible points). An IR
    that declares its objective a sum of squares (``ir.structure.sum_of_squares``, the
    tracking error Q = 2 F_wᵀ W F_w) is convex by construction; other quadratics are
    checked on Q's support by a dense eigendecomposition."""
    if ir.structure.sum_of_squares:
        return
    support = np.unique(f.Q.nonzero()[0])
    if support.size > CONVEXITY_CHECK_MAX:
        raise BackendRefused(f"outer approximation needs a convex objective; Q couples "
                             f"{support.size} columns, too many to verify it here")
    if not support.size:
        return
    dense = f.Q[support][:, support].toarray()
    eig = np.linalg.eigvalsh(dense)
    if eig[0] < -1e-9 * max(1.0, float(np.abs(eig).max())):
        raise BackendRefused("HiGHS with outer approximation needs a convex objective "
                             f"(Q has eigenvalue {eig[0]:.3g} < 0 for sense {ir.sense})")


class _Exact:
    """Exact upper bounds: the task's level sequence through FinalError (eq 2.7 as
    arrays, the rule enumerate and the osqp B&B use), else f at the rounded point. The
    sequence is read from the IR's declared one-hot columns (``ir.structure.one_hot``)."""

    def __init__(self, ir: "IRModel", task, f: Quadratic):
        self.f, self.et, self.z = f, None, None
        scaling = ir.scaling
        self.col = scaling.col_scale if scaling is not None else np.ones(ir.n_vars)
        self.obj = scaling.obj_scale if scaling is not None else 1.0
        if (task is not None and getattr(task, "objective", None) == "error"
                and ir.structure.one_hot is not None and ir.sense == "min"):
            from pzc.solvers.final_error import FinalError

            self.et, self.z = FinalError(task), ir.structure.one_hot

    def levels(self, x: np.ndarray) -> Optional[np.ndarray]:
        if self.z is None:
            return None
        Z = (x * self.col)[self.z.slice].reshape(self.z.shape)
        return np.argmax(Z, axis=1)

    def value(self, x: np.ndarray) -> float:
        """Scaled objective at a feasible point (integer columns already rounded)."""
        if self.et is None:
            return self.f.value(x)
        seq = self.levels(x)
        return self.et.sequence_error(seq) / self.obj


class OuterApproximation:
    """One persistent ``highspy.Highs``: the IR's rows and integrality, the residual
    columns rho_j with their equality rows, the epigraph columns η'_j and the cuts."""

    def __init__(self, ir: "IRModel", task, options: SolveOptions):
        from pzc.solvers.highs import canonical_csr, integer_bounds
        from pzc.solvers.oa_residuals import factor

        self.ir, self.options, self.n = ir, options, ir.n_vars
        self.f = Quadratic.of(ir)
        check_convex(ir, self.f)
        self.exact = _Exact(ir, task, self.f)
        lb, ub, self.is_int = integer_bounds(ir)
        self.lb, self.ub = lb, ub
        self.res = factor(self.f.Q, self.f.c, self.f.c0, lb, ub)
        self.r = self.res.rank
        # η_j = sigma_j·η'_j, rho_j = tau_j·rho'_j, tau = √sigma (``rescale``)
        self.sigma = np.ones(self.r)
        self.cut_rows: list[tuple[int, float]] = []  # (residual j, tangent point r̂)
        self.points: set = set()
        self.h = None
        self.node_budget = int(options.node_limit) if options.node_limit else NODE_BUDGET
        self.best_x, self.ub_value = None, np.inf
        # minimize error is a sum of squares: f >= 0 whatever f*'s rounding (-7e-14 at 60 steps)
        self.lb_value = 0.0 if ir.structure.sum_of_squares and ir.sense == "min" else -np.inf
        self.nodes, self.rounds, self.rescales = 0, 0, 0
        self.last_status = ""
        self.active_cuts = 0
        self._build()

    # ------------------------------------------------------------------ model
    @property
    def tau(self) -> np.ndarray:
        return np.sqrt(self.sigma)  # exact: powers of four

    def _rows(self) -> sp.csr_matrix:
        """[A 0 0; U_S -tau·diag(d) 0]: the IR's rows, then u_j·x - d_j tau rho'_j = -a_j."""
        res, r, n = self.res, self.r, self.n
        tie = sp.csr_matrix((res.U.ravel(), (np.repeat(np.arange(r), res.support.size),
                             np.tile(res.support, r))), shape=(r, n))
        top = sp.hstack([sp.csr_matrix(self.ir.A), sp.csr_matrix((self.ir.n_rows, 2 * r))])
        bottom = sp.hstack([tie, sp.diags(-res.d * self.tau), sp.csr_matrix((r, r))])
        return sp.csr_matrix(sp.vstack([top, bottom]))

    def _objective_scale(self) -> float:
        """HiGHS minimises (c_perp·x + sum kappa_j sigma η'_j) / s, s a power of two."""
        top = max(float((self.res.kappa * self.sigma).max(initial=0.0)),
                  float(np.abs(self.res.c_perp).max(initial=0.0)), 1e-300)
        return float(np.exp2(np.round(np.log2(top))))

    def _build(self) -> None:
        """A new ``Highs``: the rows, the columns and every cut so far."""
        from pzc.solvers.highs import canonical_csr, new_highs, pass_arrays, set_options

        self.A = canonical_csr(self._rows())
        self.h = new_highs(self.options.verbose)
        set_options(self.h, self.options)
        for key, value in TOLERANCES:
            self.h.setOptionValue(key, value)
        self.h.setOptionValue("mip_improving_solution_save", True)
        r, res, ir = self.r, self.res, self.ir
        self.obj_s = self._objective_scale()
        cost = np.concatenate([res.c_perp, np.zeros(r), res.kappa * self.sigma]) / self.obj_s
        rho_box = np.full(r, 1.0 / self.tau)  # |rho_j| <= 1 for bounded columns (d_j)
        bounded = np.isfinite(self.lb[res.support]).all() and np.isfinite(self.ub[res.support]).all()
        rho_lb = -rho_box if bounded else np.full(r, -np.inf)
        rho_ub = rho_box if bounded else np.full(r, np.inf)
        pass_arrays(self.h, self.A, np.append(ir.row_lo, -res.a), np.append(ir.row_hi, -res.a),
                    cost, 0.0, np.concatenate([self.lb, rho_lb, np.zeros(r)]),
                    np.concatenate([self.ub, rho_ub, np.full(r, np.inf)]),
                    np.concatenate([self.is_int, np.zeros(2 * r, bool)]), False, name=ir.name)
        self.active_cuts = 0
        for j, point in self.cut_rows:
            self._add_row(j, point)

    def rescale(self) -> bool:
        """HiGHS's row tolerance is absolute (1e-9): in the columns η'_j = η_j/sigma_j
        and rho'_j = rho_j/tau_j it is sigma_j·1e-9 in rho_j² units. After each round
        the model is rebuilt with sigma_j = the power of four at most V/(64 kappa_j),
        V = sum_j kappa_j rho_j² at the incumbent, when that lowers some sigma_j (False
        otherwise): the tolerance follows the incumbent down (on examples/sensing.pzs
        `single` V is ~1e-8 of f(0)), every term's coefficient kappa_j sigma_j is about
        V/64, and a point with |rho'_j| > CUT_P_MAX costs more than 16 V."""
        if self.best_x is None or not self.r:
            return False
        rho = self.res.rho(self.best_x)
        total = max(float(self.res.kappa @ (rho * rho)), 1e-300)
        ratio = np.maximum(total / (64.0 * self.res.kappa), 1e-300)
        target = np.minimum(np.exp2(2 * np.floor(np.log2(ratio) / 2)), self.sigma)
        if np.all(target >= self.sigma):
            return False
        self.sigma = target
        self.rescales += 1
        self._build()
        return True

    # ------------------------------------------------------------------ cuts
    def add_cut(self, j: int, point: float) -> bool:
        """Tangent η_j >= 2 r̂ rho_j - r̂² at r̂ = point; False when cut there already."""
        key = (j, float(f"{point:.15g}"))
        if key in self.points:
            return False
        self.points.add(key)
        self.cut_rows.append((j, point))
        self._add_row(j, point)
        return True

    def add_cuts_at(self, x: np.ndarray) -> int:
        """The tangents at x's residuals; how many were new."""
        return sum(self.add_cut(j, float(v)) for j, v in enumerate(self.res.rho(x)))

    @property
    def cuts(self) -> int:
        return len(self.cut_rows)

    def _add_row(self, j: int, point: float) -> None:
        """η'_j - 2p rho'_j >= -p² with p = r̂/tau_j, when |p| <= CUT_P_MAX: the row's
        coefficients stay within 2^13 of each other. Left out, a cut only weakens the
        MILP (every cut is valid; and one beyond CUT_P_MAX matters only where f > 16 UB,
        ``rescale``); it is kept for a later rebuild."""
        p = point / self.tau[j]
        if abs(p) > CUT_P_MAX:
            return
        n, r = self.n, self.r
        idx = np.array([n + j, n + r + j], dtype=np.int32)
        vals = np.array([-2.0 * p, 1.0])
        if p == 0.0:
            idx, vals = idx[1:], vals[1:]
        self.h.addRow(-p * p, np.inf, int(idx.size), idx, vals)
        self.active_cuts += 1

    def initial_cuts(self) -> None:
        """A ladder of tangents per residual: 0 and ±2^(-k/2) down to LADDER_FLOOR, so
        the cuts underestimate rho² by at most 3 % above the floor (tangents at r̂ and
        √2·r̂ meet 3 % below the parabola) before any round, and at the free response
        (x = 0 clipped to the bounds)."""
        steps = int(np.ceil(-2 * np.log2(LADDER_FLOOR)))
        ladder = np.exp2(-0.5 * np.arange(steps + 1))
        for j in range(self.r):
            self.add_cut(j, 0.0)
            for point in ladder:
                self.add_cut(j, float(point))
                self.add_cut(j, -float(point))
        self.add_cuts_at(np.clip(np.zeros(self.n), self.lb, self.ub))

    # ------------------------------------------------------------------ points
    def rounded(self, col_value) -> np.ndarray:
        """The IR's columns of a HiGHS point, integer columns rounded exactly."""
        x = np.asarray(col_value, float)[:self.n].copy()
        x[self.is_int] = np.round(x[self.is_int])
        return np.clip(x, self.lb, self.ub)

    def offer(self, x: np.ndarray) -> int:
        """A feasible point of the MILP: exact value, keep the best, cut there."""
        v = self.exact.value(x)
        if v < self.ub_value:
            self.ub_value, self.best_x = v, x.copy()
        return self.add_cuts_at(x)

    def mip_start(self) -> None:
        """The best point with rho_j and η'_j = rho_j² / sigma (on or above every cut)."""
        if self.best_x is None:
            return
        rho = self.res.rho(self.best_x)
        col = np.concatenate([self.best_x, rho / self.tau, rho * rho / self.sigma])
        idx = np.arange(col.size, dtype=np.int32)
        self.h.setSolution(int(idx.size), idx, col.astype(np.float64))

    # ------------------------------------------------------------------ loop
    def _remaining(self) -> Optional[float]:
        if self.options.time_limit is None:
            return None
        return max(self.options.time_limit - (time.perf_counter() - self.t0), 0.0)

    def _gap_floor(self) -> float:
        """The absolute part of the stopping test: OA_ABS_GAP, or what rounding leaves
        of f's cancelling terms (ABS_ULPS ulps of res.scale, e.g. the free-response
        error, plus the c_perp noise left out), whichever is larger."""
        res = getattr(self, "res", None)
        if res is None:
            return OA_ABS_GAP
        return max(OA_ABS_GAP, ABS_ULPS * np.finfo(float).eps * res.scale + res.dropped)

    def _gap_tolerance(self) -> float:
        return max(OA_REL_GAP * abs(self.ub_value), self._gap_floor())

    def gap_closed(self) -> bool:
        return self.ub_value - self.lb_value <= self._gap_tolerance()

    def bound_contradicted(self) -> bool:
        """The MILP's bound above the exact value of a feasible point by more than the
        tolerance: the cuts lie below f everywhere, so only numerics can do that (it
        did with the cuts written over x: examples/sensing.pzs `single`, bound 3.2e-4
        against a feasible 1.05e-4); nothing is proved then."""
        return self.lb_value - self.ub_value > self._gap_tolerance()

    def _round_limits(self) -> Optional[str]:
        """Set this round's node limit (what is left of the budget) and the safety-net
        clock; "budget" or "limit" when nothing is left."""
        left = self.node_budget - self.nodes
        if left <= 0:
            return "budget"
        self.h.setOptionValue("mip_max_nodes", int(min(left, NODES_PER_ROUND)))
        rem = self._remaining()
        if rem is not None:
            if rem <= 0:
                return "limit"
            self.h.setOptionValue("time_limit", float(rem))
        return None

    def solve_round(self) -> str:
        """One MILP; returns "closed", "infeasible", "budget", "limit", "stalled",
        "contradicted", "error" or "more"."""
        stop = self._round_limits()
        if stop:
            return stop
        self.mip_start()
        self.h.run()
        self.rounds += 1
        info = self.h.getInfo()
        self.nodes += int(info.mip_node_count)
        key = self.h.getModelStatus().name
        self.last_status = key
        if key == "kInfeasible":
            return "infeasible" if self.best_x is None else "error"
        bound = float(info.mip_dual_bound)
        if (key == "kOptimal" or _is_limit(key)) and np.isfinite(bound):
            # the MILP's dual bound, also of a round stopped by a limit, bounds the MIQP
            self.lb_value = max(self.lb_value, self.res.f_star + bound * self.obj_s)
        if int(info.primal_solution_status) != 2:
            return self._stopped(key) if _is_limit(key) else "error"
        new = self.offer(self.rounded(self.h.getSolution().col_value))
        for saved in self.h.getSavedMipSolutions()[-MAX_CUTS_PER_ROUND:]:
            new += self.offer(self.rounded(saved.col_value))
        if self.bound_contradicted():
            return "contradicted"
        if self.gap_closed():
            return "closed"
        if key != "kOptimal":
            return self._stopped(key) if _is_limit(key) else "error"
        rescaled = self.rescale()
        return "more" if new or rescaled else "stalled"

    def _stopped(self, key: str) -> str:
        """A round HiGHS stopped at a limit: the node budget (deterministic) or the
        clock (the safety net)."""
        return "limit" if key == "kTimeLimit" else "budget"

    def run(self) -> Solution:
        self.t0 = time.perf_counter()
        self.initial_cuts()
        state = "more"
        while state == "more" and self.rounds < MAX_ROUNDS:
            state = self.solve_round()
        if state == "more":
            state = "rounds"
        return self._solution(state)

    # ------------------------------------------------------------------ result
    def _info(self) -> dict:
        gap = (self.ub_value - self.lb_value) / max(abs(self.ub_value), 1e-300) \
            if np.isfinite(self.ub_value) and np.isfinite(self.lb_value) else np.inf
        if self.bound_contradicted():
            gap = np.inf  # the bound proves nothing
        return {"method": METHOD, "rounds": self.rounds, "cuts": self.cuts,
                "nodes": self.nodes, "node_budget": self.node_budget,
                "residuals": self.r, "gap": float(max(gap, 0.0)), "eta_rescales": self.rescales,
                "gap_floor": float(self._gap_floor() * self.exact.obj),  # physical units
                # physical units (the Solution's objective and bound are scaled, like
                # every MILP back end's, and unscaled by pzc.pipeline.solve)
                "upper_bound": float(self.ub_value * self.exact.obj),
                # HiGHS's bound can pass UB within the tolerance: then UB is the bound
                "lower_bound": float(min(self.lb_value, self.ub_value) * self.exact.obj),
                "exact_values": "level sequence (FinalError)" if self.exact.et is not None
                else "objective at the rounded point"}

    def _infeasible(self, why: str) -> Solution:
        return Solution(Status.INFEASIBLE, solver="highs-oa", message=why, nodes=self.nodes,
                        info=self._info(), solve_s=time.perf_counter() - self.t0)

    def _messages(self) -> dict:
        return {"closed": "outer approximation closed the gap",
                "budget": f"node budget {self.node_budget} reached (deterministic; "
                "SolveOptions.node_limit sets it)",
                "limit": "the time limit (a safety net) cut the search short",
                "rounds": f"round limit {MAX_ROUNDS} reached",
                "stalled": "no new cut point (MILP tolerances); gap not closed",
                "error": f"HiGHS ended a round with {self.last_status}",
                "contradicted": "HiGHS's MILP bound exceeds the exact value of a feasible "
                "sequence (numerical trouble): not proved optimal"}

    def _solution(self, state: str) -> Solution:
        elapsed = time.perf_counter() - self.t0
        if state == "infeasible":
            return self._infeasible("HiGHS proved the MILP (the IR's rows) infeasible")
        done = f"{self.rounds} MILP round(s), {self.cuts} tangent cuts, {self.nodes} nodes"
        if self.best_x is None:
            status = (Status.TIME_LIMIT if state == "limit" else
                      Status.UNKNOWN if state in ("budget", "rounds") else Status.ERROR)
            return Solution(status, solver="highs-oa", nodes=self.nodes, info=self._info(),
                            solve_s=elapsed, message=f"{self._messages()[state]} before a "
                            f"feasible point was found ({done})")
        info = self._info()
        status = Status.OPTIMAL if state == "closed" else Status.FEASIBLE
        message = f"{self._messages()[state]} ({done}" + \
            (")" if state == "closed" else f", gap {info['gap']:.3g})")
        sign = -1.0 if self.ir.sense == "max" else 1.0
        lb = -np.inf if state == "contradicted" else min(self.lb_value, self.ub_value)
        if state != "closed":
            info["limit"] = {"limit": "time", "budget": "nodes", "rounds": "rounds"}.get(state, "other")
        return Solution(status, x=self.best_x, objective=sign * self.ub_value,
                        bound=sign * lb if np.isfinite(lb) else None,
                        nodes=self.nodes, levels=None, info=info, solver="highs-oa",
                        message=message, solve_s=elapsed)


def _is_limit(key: str) -> bool:
    """A HiGHS model status that means "stopped by a limit" (pzc.solvers.highs)."""
    from pzc.solvers.highs import LIMIT, STATUS_TABLE

    return STATUS_TABLE.get(key, (None, ""))[0] == LIMIT


def solve_oa(ir: "IRModel", task=None, options: SolveOptions = SolveOptions()) -> Solution:
    """``minimize error`` (any convex quadratic with integer columns) on HiGHS by outer
    approximation; see the module docstring. Objective and bound in scaled units, with
    ``x`` (scaled), like the other MILP back ends."""
    if not ir.is_mip:
        raise ValueError("solve_oa is for models with integer columns")
    t0 = time.perf_counter()
    oa = OuterApproximation(ir, task, options)
    build_s = time.perf_counter() - t0
    sol = oa.run()
    sol.build_s = build_s
    return sol

"""Outer approximation on HiGHS for a convex quadratic objective with integer columns
(``minimize error``, thesis eq 2.9 with weights / eq 4.17), which HiGHS cannot take as
a mixed-integer QP.

Accepts: a (scaled) IR ``min c0 + c·x + ½xᵀQx`` with Q positive semidefinite (or
``max`` with Q negative semidefinite), linear rows, binary/integer columns; optionally
the :class:`~pzc.compiler.problem.DiscreteTask`, whose exact sequence evaluation
(:class:`~pzc.backends.error_terms.ErrorTerms`) then gives the upper bound.

The objective of ``minimize error`` is f = sum_i w_i (s_i - t_i)² of the final signals
s = F x + f0 (``error-objective`` pass), i.e. f(x) = c0 + c·x + ½xᵀQx with
Q = 2 F_wᵀ W F_w of rank <= the number of weighted final lines. The scaled IR holds the
same f divided by ``obj_scale`` in the scaled columns x_s = x / col_scale, so a tangent
of the IR's quadratic in the scaled columns *is* the tangent of f(s) at the same point,
scaled; cuts are built from the IR's own (Q, c, c0) and need no separate final map.

Method (Duran-Grossmann outer approximation, exact for a convex objective):

    min η  s.t.  the IR's rows and integrality,
                 η >= f(x_k) + ∇f(x_k)·(x - x_k)    for every cut point x_k.

Each tangent lies below the convex f everywhere, so the MILP's bound on η is a lower
bound LB of the MIQP; each MILP solution x_k is feasible, so f(x_k) is an upper bound
(exact: from the level sequence when the task is given). Initial cuts: at x = 0 (all
indicators off: the free response), at the optimum of the continuous QP relaxation
(HiGHS QP), and η >= 0 for ``minimize error`` (a sum of squares; the cut at the
target). Every round adds the tangents at the MILP's incumbent and at the improving
solutions HiGHS saved on the way (``addRow`` on one persistent ``Highs``, rebuilt with
every cut only when η is rescaled, below), and passes the best point as a MIP start. Since f - tangent_k = ½(x - x_k)ᵀQ(x - x_k) depends only
on the rank-r image of x (r = 2 for theta and omega), the cuts close in few rounds.

Stop: UB - LB <= max(OA_REL_GAP·|UB|, OA_ABS_GAP) -> OPTIMAL; the MILP proved no point
is feasible -> INFEASIBLE; the round or time limit -> FEASIBLE with ``info["gap"]``;
LB above UB by more than that tolerance (the MILP's numerics, ``bound_contradicted``)
-> FEASIBLE without a bound.
The MILP tolerances are tightened (``TOLERANCES``); HiGHS's row tolerance is absolute,
so when the gap stalls at it (no new cut point) the column η' = η/σ is rescaled with σ
a power of two 2^-6 below the incumbent's value (``rescale``), measured necessary on
small optima (three-level seed 1 of tests/test_error_objective.py: gap 1.3e-6 -> 1e-11).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Optional

import numpy as np
import scipy.sparse as sp

from pzc.backends.base import BackendRefused, SolveOptions
from pzc.ir import Solution, Status, VarKind

if TYPE_CHECKING:
    from pzc.ir import IRModel

OA_REL_GAP = 1e-9  # the stopping test UB - LB <= max(1e-9 |UB|, 1e-12)
OA_ABS_GAP = 1e-12
MAX_ROUNDS = 200  # MILPs; the measured tasks close in <= ~20
MAX_CUTS_PER_ROUND = 10  # incumbent + saved improving solutions
# a cut row violated by 1e-6 (HiGHS's default MIP tolerance) would lower η by far more
# than the 1e-9 relative gap test allows. Not tighter: with mip_feasibility_tolerance
# 1e-10 and a MIP start, HiGHS 1.16 closed examples/error.pzs `recovery` at the start's
# value (7.77 instead of 0.103 with a feasible point of all rows); 1e-9 is right there.
TOLERANCES = (("mip_feasibility_tolerance", 1e-9), ("primal_feasibility_tolerance", 1e-9),
              ("mip_rel_gap", 1e-11), ("mip_abs_gap", 1e-13))
# HiGHS's QP solver can crawl on an ill-conditioned (e.g. unscaled) model: the relaxation
# cut is skipped when it does not finish in this time (the MILP rounds still converge)
RELAXATION_S = 2.0
CONVEXITY_CHECK_MAX = 3000  # columns of Q's support checked by a dense eigendecomposition
METHOD = "outer approximation: HiGHS MILPs with tangent cuts of the convex objective"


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
    """Refuse a non-convex objective (tangents would cut off feasible points). The
    ``error-objective`` pass writes Q = 2 F_wᵀ W F_w, convex by construction; other
    quadratics are checked on Q's support by a dense eigendecomposition."""
    if "error-objective" in ir.passes:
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
    """Exact upper bounds: the task's level sequence through ErrorTerms (eq 2.7 as
    arrays, the rule enumerate and the osqp B&B use), else f at the rounded point."""

    def __init__(self, ir: "IRModel", task, f: Quadratic):
        self.f, self.et, self.z = f, None, None
        scaling = ir.scaling
        self.col = scaling.col_scale if scaling is not None else np.ones(ir.n_vars)
        self.obj = scaling.obj_scale if scaling is not None else 1.0
        from pzc.compiler.problem import DiscreteTask

        if (isinstance(task, DiscreteTask) and getattr(task, "objective", None) == "error"
                and ir.has_var_block("z") and ir.sense == "min"):
            from pzc.backends.error_terms import ErrorTerms

            self.et, self.z = ErrorTerms(task), ir.var_block("z")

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
    """One persistent ``highspy.Highs``: the IR's rows, integrality and a column η."""

    def __init__(self, ir: "IRModel", task, options: SolveOptions):
        from pzc.backends.highs import canonical_csr, integer_bounds

        self.ir, self.options, self.n = ir, options, ir.n_vars
        self.f = Quadratic.of(ir)
        check_convex(ir, self.f)
        self.exact = _Exact(ir, task, self.f)
        lb, ub, self.is_int = integer_bounds(ir)
        self.lb, self.ub = lb, ub
        self.A = canonical_csr(sp.hstack([sp.csr_matrix(ir.A), sp.csr_matrix((ir.n_rows, 1))]))
        sum_of_squares = "error-objective" in ir.passes and ir.sense == "min"
        self.eta_lb = 0.0 if sum_of_squares else -np.inf  # the cut at the target: f >= 0
        self.sigma = 1.0  # η = sigma·η' (rescaled when the tolerances stall the gap)
        self.cut_rows: list[tuple[np.ndarray, float]] = []
        self.points: set = set()
        self.h = None
        self._build()
        self.best_x, self.ub_value, self.lb_value = None, np.inf, -np.inf
        self.nodes, self.rounds, self.rescales = 0, 0, 0
        self.last_status = ""

    def _build(self) -> None:
        """A new ``Highs``: the IR's rows, the column η' (minimised) and every cut so far."""
        from pzc.backends.highs import new_highs, pass_arrays, set_options

        self.h = new_highs(self.options.verbose)
        set_options(self.h, self.options)
        for key, value in TOLERANCES:
            self.h.setOptionValue(key, value)
        self.h.setOptionValue("mip_improving_solution_save", True)
        c = np.zeros(self.n + 1)
        c[-1] = 1.0
        ir = self.ir
        pass_arrays(self.h, self.A, ir.row_lo, ir.row_hi, c, 0.0,
                    np.append(self.lb, self.eta_lb / self.sigma), np.append(self.ub, np.inf),
                    np.append(self.is_int, False), False, name=ir.name)
        for g, b in self.cut_rows:
            self._add_row(g, b)

    def rescale(self) -> bool:
        """η's feasibility tolerance (absolute) is then ``sigma``·1e-9; when it stalls the
        gap, rebuild with sigma a power of two 2^-6 below the incumbent's value. False
        when that would not lower sigma."""
        target = float(np.exp2(np.floor(np.log2(max(abs(self.ub_value), 1e-300))) - 6))
        if not np.isfinite(self.ub_value) or target >= self.sigma / 2:
            return False
        self.sigma = target
        self.rescales += 1
        self._build()
        return True

    # ------------------------------------------------------------------ cuts
    def add_cut(self, x: np.ndarray) -> bool:
        """Tangent row η - g·x >= b at x; False when x was cut already."""
        key = np.round(x, 12).tobytes()
        if key in self.points:
            return False
        self.points.add(key)
        g, b = self.f.tangent(x)
        self.cut_rows.append((g, b))
        self._add_row(g, b)
        return True

    @property
    def cuts(self) -> int:
        return len(self.cut_rows)

    def _add_row(self, g: np.ndarray, b: float) -> None:
        """η' - (g/sigma)·x >= b/sigma, i.e. η >= g·x + b."""
        nz = np.flatnonzero(g)
        idx = np.append(nz, self.n).astype(np.int32)
        vals = np.append(-g[nz] / self.sigma, 1.0)
        self.h.addRow(float(b) / self.sigma, np.inf, int(idx.size), idx, vals.astype(np.float64))

    def initial_cuts(self) -> str:
        """Tangents at x = 0 (the free response) and at the continuous relaxation's
        optimum (HiGHS QP, at most RELAXATION_S); returns "infeasible" when the
        relaxation proves it, else "ok"."""
        self.add_cut(np.clip(np.zeros(self.n), self.lb, self.ub))
        from pzc.backends.highs import HighsBackend

        relaxed = replace(self.ir, kinds=np.zeros_like(self.ir.kinds))
        rem = self._remaining()
        budget = RELAXATION_S if rem is None else min(RELAXATION_S, rem / 4)
        opts = SolveOptions(time_limit=budget, threads=self.options.threads)
        sol = HighsBackend().solve(relaxed, None, opts)
        if sol.status == Status.INFEASIBLE:
            return "infeasible"
        if sol.status.has_solution and sol.x is not None:
            self.add_cut(np.clip(np.asarray(sol.x, float), self.lb, self.ub))
            if sol.status == Status.OPTIMAL and sol.bound is not None:
                self.lb_value = max(self.lb_value, (-1 if self.ir.sense == "max" else 1) * sol.bound)
        return "ok"

    # ------------------------------------------------------------------ points
    def rounded(self, col_value) -> np.ndarray:
        """The IR's columns of a HiGHS point, integer columns rounded exactly."""
        x = np.asarray(col_value, float)[:self.n].copy()
        x[self.is_int] = np.round(x[self.is_int])
        return np.clip(x, self.lb, self.ub)

    def offer(self, x: np.ndarray) -> None:
        """A feasible point of the MILP: exact value, keep the best, cut there."""
        v = self.exact.value(x)
        if v < self.ub_value:
            self.ub_value, self.best_x = v, x.copy()
        self.add_cut(x)

    def mip_start(self) -> None:
        """The best point with η' at its exact value (feasible: it lies on its own cut)."""
        if self.best_x is None:
            return
        col = np.append(self.best_x, self.ub_value / self.sigma)
        idx = np.arange(self.n + 1, dtype=np.int32)
        self.h.setSolution(int(idx.size), idx, col.astype(np.float64))

    # ------------------------------------------------------------------ loop
    def _remaining(self) -> Optional[float]:
        if self.options.time_limit is None:
            return None
        return max(self.options.time_limit - (time.perf_counter() - self.t0), 0.0)

    def _gap_tolerance(self) -> float:
        return max(OA_REL_GAP * abs(self.ub_value), OA_ABS_GAP)

    def gap_closed(self) -> bool:
        return self.ub_value - self.lb_value <= self._gap_tolerance()

    def bound_contradicted(self) -> bool:
        """HiGHS's MILP bound above the exact value of a feasible point: a tangent lies
        below f everywhere, so only the MILP's numerics can do that (measured: examples/
        sensing.pzs `single`, bound 3.2e-4 against a feasible 6.2e-6, the objective 1e-8
        of its free-response scale); nothing is proved then."""
        return self.lb_value - self.ub_value > self._gap_tolerance()

    def solve_round(self) -> str:
        """One MILP; returns "closed", "infeasible", "limit", "stalled", "error" or "more"."""
        rem = self._remaining()
        if rem is not None:
            if rem <= 0:
                return "limit"
            self.h.setOptionValue("time_limit", float(rem))
        self.mip_start()
        self.h.run()
        self.rounds += 1
        info = self.h.getInfo()
        self.nodes += int(info.mip_node_count)
        key = self.h.getModelStatus().name
        self.last_status = key
        if key == "kInfeasible":
            return "infeasible" if self.best_x is None else "error"
        has_primal = int(info.primal_solution_status) == 2
        bound = float(info.mip_dual_bound)
        if (key == "kOptimal" or _is_limit(key)) and np.isfinite(bound):
            # the MILP's dual bound, also of a round stopped by a limit, bounds the MIQP
            self.lb_value = max(self.lb_value, bound * self.sigma)
        if not has_primal:
            return "limit" if _is_limit(key) else "error"
        points = [self.rounded(self.h.getSolution().col_value)]
        for saved in self.h.getSavedMipSolutions()[-MAX_CUTS_PER_ROUND:]:
            points.append(self.rounded(saved.col_value))
        before = self.cuts
        for x in points:
            self.offer(x)
        new = self.cuts - before
        if self.bound_contradicted():
            return "contradicted"
        if self.gap_closed():
            return "closed"
        if key != "kOptimal":
            return "limit" if _is_limit(key) else "error"
        return "more" if new or self.rescale() else "stalled"

    def run(self) -> Solution:
        self.t0 = time.perf_counter()
        if self.initial_cuts() == "infeasible":
            return self._infeasible("the continuous relaxation is infeasible (HiGHS)")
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
                "nodes": self.nodes, "gap": float(max(gap, 0.0)), "eta_rescales": self.rescales,
                # physical units (the Solution's objective and bound are scaled, like
                # every MILP back end's, and unscaled by pzc.api.solve)
                "upper_bound": float(self.ub_value * self.exact.obj),
                "lower_bound": float(self.lb_value * self.exact.obj),
                "exact_values": "level sequence (ErrorTerms)" if self.exact.et is not None
                else "objective at the rounded point"}

    def _infeasible(self, why: str) -> Solution:
        return Solution(Status.INFEASIBLE, solver="highs-oa", message=why, nodes=self.nodes,
                        info=self._info(), solve_s=time.perf_counter() - self.t0)

    def _solution(self, state: str) -> Solution:
        elapsed = time.perf_counter() - self.t0
        if state == "infeasible":
            return self._infeasible("HiGHS proved the MILP (the IR's rows) infeasible")
        timed_out = state == "limit" and self.last_status in ("", "kTimeLimit")
        if self.best_x is None:
            status = (Status.TIME_LIMIT if timed_out else
                      Status.UNKNOWN if state in ("limit", "rounds") else Status.ERROR)
            return Solution(status, solver="highs-oa", nodes=self.nodes, info=self._info(),
                            solve_s=elapsed, message=f"outer approximation ended ({state}) "
                            "before a feasible point was found")
        done = f"{self.rounds} MILP round(s), {self.cuts} tangent cuts"
        messages = {"closed": f"outer approximation closed the gap ({done})",
                    "limit": "time limit reached" if self.last_status in ("", "kTimeLimit")
                    else f"HiGHS stopped a round at {self.last_status}", "rounds": f"round limit {MAX_ROUNDS} reached",
                    "stalled": "no new cut point (MILP tolerances); gap not closed",
                    "error": f"HiGHS ended a round with {self.last_status}",
                    "contradicted": "HiGHS's MILP bound exceeds the exact value of a feasible "
                    "sequence (numerical trouble): not proved optimal"}
        status = Status.OPTIMAL if state == "closed" else Status.FEASIBLE
        message = messages[state] if state == "closed" else \
            f"{messages[state]} ({done}, gap {self._info()['gap']:.3g})"
        sign = -1.0 if self.ir.sense == "max" else 1.0
        lb = -np.inf if state == "contradicted" else min(self.lb_value, self.ub_value)
        info = self._info()
        if state != "closed":
            info["limit"] = "time" if timed_out else "other"
        return Solution(status, x=self.best_x, objective=sign * self.ub_value,
                        bound=sign * lb if np.isfinite(lb) else None,
                        nodes=self.nodes, levels=None, info=info, solver="highs-oa",
                        message=message, solve_s=elapsed)


def _is_limit(key: str) -> bool:
    """A HiGHS model status that means "stopped by a limit" (pzc.backends.highs)."""
    from pzc.backends.highs import LIMIT, STATUS_TABLE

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

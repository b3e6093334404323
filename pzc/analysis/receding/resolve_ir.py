"""Receding-horizon re-solves as row shifts of one compiled MILP (level circuits, IR back ends).

This is the lowered form of the loop's re-targeting (:func:`~pzc.analysis.receding.
resolve_dp.retarget`), kept as an optimisation for the back ends that translate the IR:
instead of lowering the remaining task at every step, the nominal IR (:func:`pzc.pipeline.
build` once) is changed in its bounds only. The lowering is linear, so for the
condensed dynamics (eq 2.7) a measured state only shifts the final rows by
S·A^(N-k)·(x_meas(k) - x_pred(k)), where x_pred(k) is the nominal state under the
applied inputs, and the past is fixed through the bounds of the level indicators
z[j, l], j < k (their transition indicators and the charge limit follow).
:func:`step_model` makes that per-step IRModel from the nominal one; nothing else of
the model changes, so each re-solve is a bound change (``benchmarks/receding_reuse.py``
measures it against rebuilding from text).

When a re-optimisation is infeasible the loop falls back to the minimum-final-error
sequence for the remaining steps: the same model with the box rows made elastic
(violation t_i >= 0 per final row, in tolerances t_i / tol_i), solved
lexicographically: first the violation of the first final line (the position the task
aims at), then that of the other lines, then the least energy. The elastic model is one
more reduction on the compiled one (:class:`ElasticFinal`), so every re-solve, nominal
or fallback, is mapped back to levels by the lowering's own inverse (``invert``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Optional, Sequence

import numpy as np
import scipy.sparse as sp

from pzc.analysis.receding.loop import RecedingInfeasible
from pzc.ir import IRModel, Solution, VarKind
from pzc.lower.chain import Chain, Lowered, Reduction
from pzc.solvers import SolveOptions, get_backend


# --------------------------------------------------------------------------- model
@dataclass(frozen=True)
class RecedingModel:
    """The nominal IR plus what a re-solve changes: the final rows (block ``final``),
    the level indicators, and the elastic fallback model built from the same IR."""

    lowered: Lowered
    ir: IRModel
    final_rows: slice
    final_signals: np.ndarray  # signal index of each final row
    row_scale: np.ndarray  # scaling of the final rows (1 when unscaled)
    fallback: Lowered  # ``lowered`` reduced by ElasticFinal
    fallback_rows: tuple[slice, slice]  # the elastic lower and upper rows
    violation: slice  # t block in the fallback model
    violation_weights: np.ndarray  # 1/tolerance per final row

    @property
    def task(self):
        return self.lowered.task

    @property
    def fallback_ir(self) -> IRModel:
        return self.fallback.ir


@dataclass(frozen=True)
class Elastic:
    """Where ElasticFinal put its columns and rows (its inverse data)."""

    n_vars: int  # columns of the model it reduced
    rows: tuple[slice, slice]  # the elastic lower and upper rows
    violation: slice  # the t block


class ElasticFinal(Reduction):
    """Pass ``receding-fallback``: the final box rows made elastic.

    Accepts: a lowered model with a row block ``final`` (scaled or not).
    Produces: the box rows switched off, t >= 0 per final row (physical units, unscaled
              columns) with lo <= F x + t and F x - t <= hi (see :func:`_elastic`).
    Inverse: the violations t as ``solution.info["violation"]``, and x without the t
             columns (so the inverses before it see the model they built).
    """

    name = "receding-fallback"

    def apply(self, lowered: Lowered):
        ir = lowered.ir
        block = ir.row_block("final")
        scale = ir.scaling.row_scale[block.slice] if ir.scaling is not None else np.ones(block.size)
        fb, lo_rows, hi_rows, t = _elastic(ir, block.slice, scale)
        return lowered.with_(fb), Elastic(ir.n_vars, (lo_rows, hi_rows), t)

    def invert(self, solution: Solution, elastic: Elastic) -> Solution:
        if solution.x is None:
            return solution
        x = np.asarray(solution.x)
        return replace(solution, x=x[:elastic.n_vars],
                       info={**solution.info, "violation": x[elastic.violation]})


def receding_model(compiled) -> RecedingModel:
    """Prepare a compiled level task for re-solves (condensed dynamics only)."""
    task = compiled.switched
    if not task.is_finite_state or compiled.lowered is None:
        raise ValueError("receding horizon row shifts work on circuits with fixed levels "
                         "(on-off, Case 1)")
    rows = [r for ld in task.actuators for r in ld.final]
    if task.objective == "error" or not all(r.is_box for r in rows):
        raise ValueError("receding horizon re-solves final boxes with a linear objective; "
                         "`minimize error` and target-only final lines are not supported")
    lowered = compiled.lowered
    if lowered.layout.dynamics != "condensed":
        raise ValueError("receding horizon re-solves shift the final rows of the condensed "
                         "dynamics; build with LoweringOptions(dynamics='condensed')")
    ir = lowered.ir
    block = ir.row_block("final")
    scale = ir.scaling.row_scale[block.slice] if ir.scaling is not None else np.ones(block.size)
    signals = np.array([r.signal for r in rows], dtype=int)
    weights = np.array([1.0 / r.tolerance if r.tolerance > 0 else 1.0 for r in rows])
    fallback = Chain([ElasticFinal()]).lower(lowered)
    elastic = fallback.trail[-1][1]
    return RecedingModel(lowered, ir, block.slice, signals, scale, fallback, elastic.rows,
                         elastic.violation, weights)


def _elastic(ir: IRModel, rows: slice, scale: np.ndarray):
    """The IR with its final rows replaced by lo <= F x + t and F x - t <= hi, t >= 0
    (t in physical signal units; the scaled row i carries t_i / row_scale_i)."""
    m = rows.stop - rows.start
    lo, hi = ir.row_lo.copy(), ir.row_hi.copy()
    F = ir.A[rows]
    lo[rows], hi[rows] = -np.inf, np.inf  # the hard box rows are switched off
    base = replace(ir, row_lo=lo, row_hi=hi, scaling=ir.scaling)
    fb, t = base.add_vars("violation", (m,), VarKind.CONTINUOUS, 0.0, np.inf, "receding-fallback",
                          note="distance of final signal i outside its box")
    F = sp.csr_matrix((F.data, F.indices, F.indptr), shape=(m, fb.n_vars))
    T = sp.csr_matrix((np.ones(m) / scale, (np.arange(m), t.start + np.arange(m))), shape=(m, fb.n_vars))
    fb, lo_b = fb.add_rows("final_elastic_lo", F + T, ir.row_lo[rows], np.inf, "receding-fallback",
                           note="F x + t >= lo")
    fb, hi_b = fb.add_rows("final_elastic_hi", F - T, -np.inf, ir.row_hi[rows], "receding-fallback",
                           note="F x - t <= hi")
    if fb.scaling is not None:  # the new columns and rows are unscaled
        s = fb.scaling
        fb = replace(fb, scaling=replace(s, col_scale=np.concatenate([s.col_scale, np.ones(m)]),
                                         row_scale=np.concatenate([s.row_scale, scale, scale])))
    return fb.mark_pass("receding-fallback"), lo_b.slice, hi_b.slice, t.slice


def step_model(rm: RecedingModel, past: Sequence[int], shift: np.ndarray,
               fallback: bool = False) -> IRModel:
    """The IR for a re-solve at step k = len(past): z[j] fixed to the applied levels
    for j < k, final rows shifted by ``shift`` (per final row, physical units: the
    measured minus the predicted contribution of x(k) to the final signals)."""
    ir = rm.fallback_ir if fallback else rm.ir
    z = rm.lowered.layout.indicators
    L = z.shape[1]
    lb, ub = ir.lb.copy(), ir.ub.copy()
    col = ir.scaling.col_scale if ir.scaling is not None else np.ones(ir.n_vars)
    for j, l in enumerate(past):
        cols = z.start + j * L + np.arange(L)
        one = (np.arange(L) == int(l)).astype(float)
        if ub[cols[int(l)]] * col[cols[int(l)]] < 0.5:
            raise ValueError(f"level {l} at step {j} is not allowed by the model")
        lb[cols] = ub[cols] = one / col[cols]
    lo, hi = ir.row_lo.copy(), ir.row_hi.copy()
    d = np.asarray(shift, float) / rm.row_scale
    blocks = rm.fallback_rows if fallback else (rm.final_rows, rm.final_rows)
    lo[blocks[0]] -= d
    hi[blocks[1]] -= d
    return replace(ir.with_bounds(lb, ub), row_lo=lo, row_hi=hi)


# --------------------------------------------------------------------------- solves
class RowShiftSolver:
    """Re-solves of one compiled level task on an IR back end: :meth:`solve` returns
    the full level sequence (past steps as given) optimal from the measured state, or
    the fallback."""

    resolved_on = "the compiled model"
    resolver = ""  # the JSON names no resolver for a level circuit

    def __init__(self, compiled, backend: str = "highs", options: SolveOptions = SolveOptions()):
        self.rm = receding_model(compiled)
        self.backend, self.be, self.options = backend, get_backend(backend), options
        task = self.rm.task
        plant = task.actuators[0].plant
        self.A, self.B, self.S, self.x0 = plant.A, plant.B, plant.S, task.actuators[0].x0
        self.voltages = task.mode_values()[:, 0]
        N = task.steps
        self.powers = [np.linalg.matrix_power(self.A, N - k) for k in range(N + 1)]

    def shift(self, past: Sequence[int], x_meas: np.ndarray) -> np.ndarray:
        """Per final row: the measured minus the predicted contribution of x(k) to the
        final signals, S·A^(N-k)·(x_meas - x_pred), k = len(past)."""
        x_pred = self.x0.astype(float).copy()
        for level in past:
            x_pred = self.A @ x_pred + self.B * self.voltages[int(level)]
        return (self.S @ self.powers[len(past)] @ (x_meas - x_pred))[self.rm.final_signals]

    def solve(self, past: Sequence[int], c_prev: np.ndarray, x_meas: np.ndarray,
              plan: Optional[np.ndarray] = None):
        """(levels, status, fallback, objective, reason, solve_s) at step len(past).
        ``c_prev`` is the level's voltage, already fixed by ``past``; without a ``plan``
        (step 0) an infeasible task raises :class:`RecedingInfeasible`."""
        rm, t0 = self.rm, time.perf_counter()
        shift = self.shift(past, x_meas)
        ir = step_model(rm, past, shift)
        sol = self.be.solve(ir, rm.task, self.options)
        if sol.status.has_solution and sol.x is not None:
            sol = rm.lowered.invert(sol)
            return (sol.levels, sol.status.value, False, sol.objective, "",
                    time.perf_counter() - t0)
        reason = sol.message or f"re-optimisation {sol.status.value}"
        if plan is None:
            raise RecedingInfeasible(reason)
        levels, _ = self.fallback(past, shift)
        return levels, "fallback", True, None, reason, time.perf_counter() - t0

    def fallback(self, past: Sequence[int], shift: np.ndarray):
        """Lexicographic minimum final error: first the violation of the first final
        line (t_0 / tol_0, the position), then the summed violation of the others
        (t_i / tol_i), then the energy; each stage caps the one before. Returns the
        levels and the violations (physical units) per final row."""
        rm = self.rm
        ir = step_model(rm, past, shift, fallback=True)
        m = rm.violation.stop - rm.violation.start
        stages = []
        for rows in ([0], list(range(1, m))):
            if rows:
                c = np.zeros(ir.n_vars)
                c[rm.violation.start + np.array(rows)] = rm.violation_weights[rows]
                stages.append(c)
        stages.append(ir.c.copy())
        model, best = ir, None
        for i, c in enumerate(stages):
            sol = self.be.solve(replace(model, c=c, c0=0.0 if i < len(stages) - 1 else ir.c0),
                                rm.task, self.options)
            if not (sol.status.has_solution and sol.x is not None):
                if best is None:
                    raise RuntimeError(f"the minimum-error fallback failed: {sol.status.value} "
                                       f"{sol.message}".rstrip())
                break  # keep the previous stage's answer
            best = sol
            if i < len(stages) - 1:  # cap this stage's value for the next ones
                cap = float(c @ sol.x)
                model, _ = model.add_rows(f"violation_cap{i}", sp.csr_matrix(c.reshape(1, -1)),
                                          -np.inf, cap * (1 + 1e-7) + 1e-9, "receding-fallback")
                if model.scaling is not None:
                    sc = model.scaling
                    model = replace(model, scaling=replace(
                        sc, row_scale=np.concatenate([sc.row_scale, [1.0]])))
        best = rm.fallback.invert(best)
        return best.levels, best.info["violation"]


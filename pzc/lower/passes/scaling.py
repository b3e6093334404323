"""Pass ``scaling``: nondimensionalise the IR so solvers see well-conditioned rows.

The raw SI model mixes coefficients like 1e-4 rad/V with 4e-7 J; HiGHS silently drops
matrix entries below 1e-9 (``small_matrix_value``). This pass:
  * scales the plant-state columns (Layout.plant_states, sparse dynamics only) by the
    largest magnitude the state can take (the response to the highest level held over
    the whole horizon, and x0); no other column is scaled, in particular not the
    circuit voltages of a mode circuit (Layout.circuit_state, see pzc.lower.driver);
  * divides every row by its largest absolute coefficient;
  * divides the objective by its largest absolute coefficient, exactly (not rounded
    to a power of two): the dearest edge, an on-off charging, then costs exactly 1,
    so HiGHS can exploit an integral objective (4-10x fewer nodes on the thesis 5.2
    study, docs/performance.md). A quadratic objective (``minimize error``) is divided
    by the largest absolute entry of the column-scaled c and Q together (c may be 0,
    e.g. targets equal to the free response); the constant c0 by the same factor.
Row and column factors are powers of two, so those are exact in floating point. The recorded
:class:`pzc.ir.Scaling` maps a scaled solution back (x = col_scale * x_scaled).
Accepts: a complete, unscaled IR. Produces: the scaled IR (last pass of the chain) and
Layout.unscaled.
Inverse: x = col_scale * x_scaled, objective and bound times obj_scale. A solution
with ``levels`` and no x comes from a structured solver that solved the task, not the
IR (enumerate, the osqp heuristic and branch and bound), and is in physical units
already. Every other solution is in the IR's units, also one without x: a MIP stopped
by its time limit before an incumbent still reports its dual bound.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from pzc.lower.chain import Lowered, Reduction
from pzc.ir import Scaling, Solution


def pow2(a: np.ndarray) -> np.ndarray:
    """Nearest power of two of each positive entry (1 for zeros)."""
    a = np.asarray(a, float)
    out = np.ones_like(a)
    pos = a > 0
    out[pos] = np.exp2(np.round(np.log2(a[pos])))
    return out


def state_magnitudes(lowered: Lowered) -> np.ndarray:
    """Per-state magnitude: peak |x| over the horizon under the largest input, or |x0|."""
    task = lowered.task
    (load,) = task.actuators
    A, B = load.plant.A, load.plant.B
    vmax = float(np.max(np.abs(task.mode_values()[:, load.node]))) or 1.0
    x, peak = load.x0.astype(float).copy(), np.abs(load.x0).astype(float)
    for _ in range(task.steps):
        x = A @ x + B * vmax
        peak = np.maximum(peak, np.abs(x))
    return np.where(peak > 0, peak, 1.0)


class ScaleModel(Reduction):
    name = "scaling"

    def refusal(self, lowered: Lowered) -> str:
        return "the IR is scaled already" if lowered.ir.scaling is not None else ""

    def apply(self, lowered: Lowered):
        ir = lowered.ir
        col = np.ones(ir.n_vars)
        xb = lowered.layout.plant_states
        if xb is not None:
            col[xb.slice] = np.tile(pow2(state_magnitudes(lowered)), lowered.task.steps)
        A = sp.csr_matrix(ir.A @ sp.diags(col))
        row_max = np.zeros(ir.n_rows)
        if A.nnz:
            row_max = np.asarray(abs(A).max(axis=1).todense()).ravel()
        row = pow2(row_max)
        A = sp.csr_matrix(sp.diags(1.0 / row) @ A)
        c = ir.c * col
        Qs = None if ir.Q is None else sp.csr_matrix(sp.diags(col) @ ir.Q @ sp.diags(col))
        obj = objective_scale(c, Qs)
        scaled = replace(
            ir,
            A=A,
            lb=ir.lb / col,
            ub=ir.ub / col,
            row_lo=ir.row_lo / row,
            row_hi=ir.row_hi / row,
            c=c / obj,
            c0=ir.c0 / obj,
            Q=None if Qs is None else sp.csr_matrix(Qs / obj),
            scaling=Scaling(col_scale=col, row_scale=row, obj_scale=obj),
        )
        return lowered.with_(scaled.mark_pass(self.name), unscaled=ir), scaled.scaling

    def invert(self, solution: Solution, scaling: Scaling) -> Solution:
        if solution.x is None and solution.levels is not None:  # a structured solver's
            return solution
        x = None if solution.x is None else np.asarray(solution.x) * scaling.col_scale
        return replace(solution, x=x, objective=unscale_objective(scaling, solution.objective),
                       bound=unscale_objective(scaling, solution.bound))


def objective_scale(c: np.ndarray, Q: sp.csr_matrix | None) -> float:
    """Largest absolute entry of the (column-scaled) linear and quadratic objective;
    1 for an all-zero objective."""
    top = float(np.max(np.abs(c))) if c.size else 0.0
    if Q is not None and Q.nnz:
        top = max(top, float(np.max(np.abs(Q.data))))
    return top if top > 0 else 1.0


def unscale_objective(scaling: Scaling | None, value: float | None) -> float | None:
    """An objective value of the scaled IR in physical units (used by ScaleModel.invert)."""
    if value is None or scaling is None:
        return value
    return value * scaling.obj_scale

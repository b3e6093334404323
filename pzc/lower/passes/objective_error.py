"""Pass ``error-objective``: the weighted squared final error as ½xᵀQx + cᵀx + c0
(finite-state tasks, whose actuator's final signals are linear in the indicators).

Accepts: Layout.final_map (F, f0) with s(N) = F x + f0 (dynamics and initial-state passes).
Produces: with F_w the rows of the weighted final lines, W = diag(w), r0 = f0 - target,
    sum_i w_i (F_i x + r0_i)² = ½ xᵀ (2 F_wᵀ W F_w) x + (2 F_wᵀ W r0)ᵀ x + r0ᵀ W r0,
i.e. Q = 2 F_wᵀ W F_w (positive semidefinite, rank <= number of lines), c, c0.
Exact for every x; on binary level indicators it is eq 2.9 / eq 4.17 with weights.
Boxes of the same lines stay rows (``final-box``); the objective is in SI units.
The IR declares it a sum of squares (``Structure.sum_of_squares``): convex, >= 0.
Inverse: none needed (the scaling pass brings the objective back).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pzc.lower.chain import Lowered, Reduction
from pzc.lower.rows import pad_columns


class ErrorObjective(Reduction):
    name = "error-objective"
    requires = ("final_map",)

    def apply(self, lowered: Lowered):
        task, ir = lowered.task, lowered.ir
        F, f0 = lowered.layout.final_map
        rows = task.error_rows
        idx = [r.signal for r in rows]
        Fw = pad_columns(F, ir.n_vars)[idx] if rows else sp.csr_matrix((0, ir.n_vars))
        w = np.array([r.weight for r in rows], dtype=float)
        r0 = np.asarray(f0, float)[idx] - np.array([r.target for r in rows], dtype=float)
        WF = sp.diags(w) @ Fw
        Q = sp.csr_matrix(2.0 * (Fw.T @ WF))
        c = 2.0 * np.asarray(WF.T @ r0).ravel() if rows else np.zeros(ir.n_vars)
        c0 = float(np.sum(w * r0 * r0))
        ir = ir.add_objective(c, c0).add_quadratic(Q).with_structure(sum_of_squares=True)
        return lowered.with_(ir.mark_pass(self.name), objective_unit="error"), None

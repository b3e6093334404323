"""Passes ``energy-objective``, ``switches-objective`` and ``error-objective``.

Accepts: level indicators and a transitions pass (Layout.indicators, edges, edge_block).
Produces: the objective, by the one of the three that runs:
energy (eqs 2.5 + 2.6 with pzc's convention, see pzc.task.automaton): the supply
energy of every edge taken, sum_k sum_j energy_J[j] e[k, j], plus the holding loss
sum_k sum_l V_l²/R·Ts z[k, l]. In joules; the scaling pass rescales it.
switches: the number of level changes, sum_k sum_j switch[j] e[k, j].
error: sum_i w_i (s_i(N) - target_i)² over the weighted final lines (thesis eq 2.9 with
weights, the open-loop objective eq 4.17), a convex quadratic in x through the final
map (Layout.final_map); see :class:`ErrorObjective`.
Inverse: none needed (the scaling pass brings the objective back to physical units).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pzc.lower.chain import Lowered, Reduction
from pzc.lower.rows import pad_columns


def _edge_weights(lowered: Lowered, key: str) -> np.ndarray:
    ir, e = lowered.ir, lowered.layout.edge_block
    N = lowered.task.steps
    w = np.array([float(d[key]) for _, _, d in lowered.layout.edges])
    c = np.zeros(ir.n_vars)
    c[e.slice] = np.tile(w, N)
    return c


class EnergyObjective(Reduction):
    name = "energy-objective"
    requires = ("indicators", "edges", "edge_block")

    def apply(self, lowered: Lowered):
        task, ir, z = lowered.task, lowered.ir, lowered.layout.indicators
        c = _edge_weights(lowered, "energy_J")
        hold = task.hold_energies()
        c[z.slice] += np.tile(hold, task.steps)
        return lowered.with_(ir.add_objective(c).mark_pass(self.name), objective_unit="J"), None


class SwitchesObjective(Reduction):
    name = "switches-objective"
    requires = ("edges", "edge_block")

    def apply(self, lowered: Lowered):
        c = _edge_weights(lowered, "switch")
        return lowered.with_(lowered.ir.add_objective(c).mark_pass(self.name),
                             objective_unit="switches"), None


class ErrorObjective(Reduction):
    """Pass ``error-objective``: the weighted squared final error as ½xᵀQx + cᵀx + c0.

    Accepts: Layout.final_map (F, f0) with s(N) = F x + f0 (dynamics and initial-state passes).
    Produces: with F_w the rows of the weighted final lines, W = diag(w), r0 = f0 - target,
        sum_i w_i (F_i x + r0_i)² = ½ xᵀ (2 F_wᵀ W F_w) x + (2 F_wᵀ W r0)ᵀ x + r0ᵀ W r0,
    i.e. Q = 2 F_wᵀ W F_w (positive semidefinite, rank <= number of lines), c, c0.
    Exact for every x; on binary level indicators it is eq 2.9 / eq 4.17 with weights.
    Boxes of the same lines stay rows (``final-box``); the objective is in SI units.
    The IR declares it a sum of squares (``Structure.sum_of_squares``): convex, >= 0.
    Inverse: none needed.
    """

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

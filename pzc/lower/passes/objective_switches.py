"""Pass ``switches-objective`` (``mode-switches-objective`` on circuits): the number of
mode changes.

Accepts: mode indicators w and a transitions pass.
Produces: with edge indicators (edge flow's f, exact; the transition indicators e, a
          lower bound a minimised count drives to the product):
              sum_k sum_j switch[j]·f[k, j]   (switch = 1 on an edge a -> b, a != b);
          without (pairwise exclusion on a circuit): continuous s[k, m] = w[k-1, m]·w[k, m]
          in [0, 1] with the exact product rows s <= w[k-1, m], s <= w[k, m],
          s >= w[k-1, m] + w[k, m] - 1 (at k = 0, w[-1] is the initial mode:
          s[0, m] = w[0, init] for m = init, else 0), and objective N - sum_{k, m} s[k, m].
          The IR sense follows task.sense (exact for either sense, except over e:
          a maximised count is refused there).
Inverse: none needed (the scaling pass brings the count back).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from pzc.ir import VarKind
from pzc.lower.chain import BothKinds, Lowered
from pzc.lower.rows import RowBuilder, edge_weights


class SwitchesObjective(BothKinds):
    names = ("switches-objective", "mode-switches-objective")
    requires = ("indicators", "transitions")

    def refusal(self, lowered: Lowered) -> str:
        why = super().refusal(lowered)
        if not why and lowered.task.sense == "maximize" and self._over_lower_bounds(lowered):
            return "the transition indicators e are lower bounds: a maximised count needs edge-flow"
        return why

    @staticmethod
    def _over_lower_bounds(lowered: Lowered) -> bool:
        return lowered.layout.edge_block is not None and lowered.layout.transitions == "pairwise"

    def apply(self, lowered: Lowered):
        task, ir = lowered.task, lowered.ir
        if lowered.layout.edge_block is not None:
            ir = ir.add_objective(edge_weights(lowered, lambda d: d["switch"]))
        else:
            ir = self._stay_rows(lowered)
        ir = replace(ir, sense="max" if task.sense == "maximize" else "min")
        return lowered.with_(ir.mark_pass(self.name), objective_unit="switches"), None

    def _stay_rows(self, lowered: Lowered):
        """N - sum s[k, m] with s[k, m] = w[k-1, m]·w[k, m] written exactly."""
        task, ir, w = lowered.task, lowered.ir, lowered.layout.indicators
        N, M = task.steps, len(task.modes)
        init = task.mode_index(task.initial_mode)
        ir, s = ir.add_vars("s", (N, M), VarKind.CONTINUOUS, 0.0, 1.0, self.name,
                            note="s[k,m] = 1 when mode m is kept from k-1 to k")
        rb, inf = RowBuilder(), float("inf")
        for m in range(M):
            rb.row([(s.index(0, m), 1.0)] + ([(w.index(0, m), -1.0)] if m == init else []),
                   0.0, 0.0)
        for k in range(1, N):
            for m in range(M):
                si, a, b = s.index(k, m), w.index(k - 1, m), w.index(k, m)
                rb.row([(si, 1.0), (a, -1.0)], -inf, 0.0)
                rb.row([(si, 1.0), (b, -1.0)], -inf, 0.0)
                rb.row([(si, 1.0), (a, -1.0), (b, -1.0)], -1.0, inf)
        ir, _ = rb.add_to(ir, "stay", self.name, "s[k,m] = w[k-1,m]·w[k,m] (exact)")
        coef = np.zeros(ir.n_vars)
        coef[s.slice] = -1.0
        return ir.add_objective(coef, constant=float(N))

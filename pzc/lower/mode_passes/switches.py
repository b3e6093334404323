"""Pass ``mode-switches-objective``: the number of mode changes.

Accepts: mode indicators w and a transitions pass.
Produces: edge flow: sum_k sum_{j not a self-loop} f[k, j] (f is exact);
          pairwise:  continuous s[k, m] = w[k-1, m]·w[k, m] in [0, 1] with the exact
                     product rows s <= w[k-1, m], s <= w[k, m], s >= w[k-1, m] + w[k, m] - 1
                     (at k = 0, w[-1] is the initial mode: s[0, m] = w[0, init] for
                     m = init, else 0), and objective N - sum_{k, m} s[k, m].
          Exact for either sense. The IR sense follows task.sense.
Inverse: none needed (the scaling pass brings the count back).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from pzc.lower.rows import RowBuilder
from pzc.lower.chain import Lowered, Reduction
from pzc.ir import VarKind


class ModeSwitchesObjective(Reduction):
    name = "mode-switches-objective"
    requires = ("indicators", "transitions")

    def apply(self, lowered: Lowered):
        task, ir, w = lowered.task, lowered.ir, lowered.layout.indicators
        N, M = task.steps, len(task.modes)
        init = task.mode_index(task.initial_mode)
        if lowered.layout.transitions == "edgeflow":
            f = lowered.layout.edge_block
            coef = np.zeros(ir.n_vars)
            for j, (a, b) in enumerate(lowered.layout.edges):
                if a != b:
                    coef[f.grid()[:, j]] = 1.0
            ir = ir.add_objective(coef)
        else:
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
            ir = ir.add_objective(coef, constant=float(N))
        ir = replace(ir, sense="max" if task.sense == "maximize" else "min")
        return lowered.with_(ir.mark_pass(self.name), objective_unit="switches"), None

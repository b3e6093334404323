"""Pass ``edge-flow``: the level sequence as a path in the time-expanded automaton.

Accepts: level indicators z[k, l].
Produces: binaries f[k, j] for every edge j (holds included) into step k,
          with flow conservation
              sum_{j out of a} f[k, j] = z[k-1, a]   (k >= 1; at k = 0: 1 for the
                                                     initial level, 0 otherwise)
              sum_{j into b}  f[k, j] = z[k, b].
          With binary z the flows are integral (a network matrix), so f[k, j] is
          exactly the indicator of taking edge j into step k: it serves as the
          switching-cost linearisation at no extra cost. The flows are declared binary
          all the same: that changes no solution, but lets HiGHS see an integral
          objective (measured 4-9x faster on the thesis 5.2 study, docs/performance.md).
Inverse: none needed (the flows are implied by z).
"""
from __future__ import annotations

import numpy as np

from pzc.lower.chain import Lowered, Reduction
from pzc.lower.rows import selector
from pzc.ir import VarKind


class EdgeFlow(Reduction):
    name = "edge-flow"
    requires = ("indicators",)

    def apply(self, lowered: Lowered):
        task, ir, z = lowered.task, lowered.ir, lowered.layout.indicators
        N, L = task.steps, len(task.modes)
        edges = task.edges()
        init = task.mode_index(task.initial_mode)
        ir, f = ir.add_vars("f", (N, len(edges)), VarKind.BINARY, 0.0, 1.0, self.name,
                            note="f[k,j] = 1 when edge j is taken into step k")
        src = np.array([a for a, _, _ in edges])
        dst = np.array([b for _, b, _ in edges])
        base = (2 * L * np.arange(N))[:, None]  # rows of step k: 2L of them, out then in
        Z = z.grid()
        rows = np.concatenate([(base + src).ravel(), (base + L + dst).ravel(),
                               (base[1:] + np.arange(L)).ravel(), (base + L + np.arange(L)).ravel()])
        cols = np.concatenate([f.grid().ravel(), f.grid().ravel(), Z[:-1].ravel(), Z.ravel()])
        vals = np.concatenate([np.ones(2 * f.size), -np.ones((N - 1) * L), -np.ones(N * L)])
        M = selector(ir.n_vars, rows, cols, vals)
        rhs = np.zeros(2 * L * N)
        rhs[init] = 1.0  # at k = 0 the flow leaves the initial level
        ir, _ = ir.add_rows("flow", M, rhs, rhs, self.name, (N, 2, L),
                            note="out of a at k-1 = z[k-1,a]; into b at k = z[k,b]")
        return lowered.with_(ir.mark_pass(self.name), transitions="edgeflow", edges=tuple(edges),
                             edge_block=f), None

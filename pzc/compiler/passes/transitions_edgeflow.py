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
"""
from __future__ import annotations

import numpy as np

from pzc.compiler.passes.base import Lowered, selector
from pzc.ir import VarKind


class EdgeFlow:
    name = "edge-flow"

    def apply(self, lowered: Lowered) -> Lowered:
        task, ir, z = lowered.task, lowered.ir, lowered.layout["levels"]
        N, L = task.steps, len(task.levels)
        edges = task.edges()
        init = task.levels.index(task.initial_level)
        ir, f = ir.add_vars("f", (N, len(edges)), VarKind.BINARY, 0.0, 1.0, self.name,
                            note="f[k,j] = 1 when edge j is taken into step k")
        rows, cols, vals, rhs = [], [], [], []
        r = 0
        for k in range(N):
            for a in range(L):  # out of level a at step k-1
                for j, (src, _, _) in enumerate(edges):
                    if src == a:
                        rows.append(r); cols.append(f.index(k, j)); vals.append(1.0)
                if k == 0:
                    rhs.append(1.0 if a == init else 0.0)
                else:
                    rows.append(r); cols.append(z.index(k - 1, a)); vals.append(-1.0)
                    rhs.append(0.0)
                r += 1
            for b in range(L):  # into level b at step k
                for j, (_, dst, _) in enumerate(edges):
                    if dst == b:
                        rows.append(r); cols.append(f.index(k, j)); vals.append(1.0)
                rows.append(r); cols.append(z.index(k, b)); vals.append(-1.0)
                rhs.append(0.0)
                r += 1
        M = selector(ir.n_vars, rows, cols, vals)
        rhs = np.array(rhs)
        ir, _ = ir.add_rows("flow", M, rhs, rhs, self.name, (N, 2, L),
                            note="out of a at k-1 = z[k-1,a]; into b at k = z[k,b]")
        return lowered.with_(ir.mark_pass(self.name), edges=edges, edge_block=f)

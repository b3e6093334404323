"""Pass ``mode-edge-flow``: the mode sequence as a path in the time-expanded mode graph.

Accepts: mode indicators w[k, m].
Produces: binaries f[k, j] for every edge j = (a, b) of the mode graph (self-loops
          included) into step k, with flow conservation
              sum_{j out of a} f[k, j] = w[k-1, a]   (k >= 1; at k = 0: 1 for the
                                                     initial mode, 0 otherwise)
              sum_{j into b}  f[k, j] = w[k, b].
          f[k, j] is fixed to 0 when a is not reachable at k-1 or b not at k. With
          binary w the flows are exactly the transition indicators, which the charge
          limit and the switches objective then use directly.
Inverse: none needed (the flows are implied by w).
"""
from __future__ import annotations

import numpy as np

from pzc.lower.rows import RowBuilder
from pzc.lower.chain import Lowered, Reduction
from pzc.ir import VarKind


class ModeEdgeFlow(Reduction):
    name = "mode-edge-flow"
    requires = ("indicators", "bounds")

    def apply(self, lowered: Lowered):
        task, w, bounds = lowered.task, lowered.layout.indicators, lowered.layout.bounds
        N, M = task.steps, len(task.modes)
        succ = task.successors()
        init = task.mode_index(task.initial_mode)
        edges = [(a, b) for a in range(M) for b in succ[a]]
        ub = np.zeros((N, len(edges)))
        for k in range(N):
            prev = {init} if k == 0 else bounds.reachable[k - 1]
            for j, (a, b) in enumerate(edges):
                ub[k, j] = float(a in prev and b in bounds.reachable[k])
        ir, f = lowered.ir.add_vars("f", (N, len(edges)), VarKind.BINARY, 0.0, ub.ravel(),
                                    self.name, note="f[k,j] = 1 when edge j is taken into step k")
        out_edges = [[j for j, e in enumerate(edges) if e[0] == a] for a in range(M)]
        in_edges = [[j for j, e in enumerate(edges) if e[1] == b] for b in range(M)]
        rb = RowBuilder()
        for k in range(N):
            for a in range(M):
                terms = [(f.index(k, j), 1.0) for j in out_edges[a]]
                if k == 0:
                    rhs = 1.0 if a == init else 0.0
                    rb.row(terms, rhs, rhs)
                else:
                    rb.row(terms + [(w.index(k - 1, a), -1.0)], 0.0, 0.0)
            for b in range(M):
                terms = [(f.index(k, j), 1.0) for j in in_edges[b]]
                rb.row(terms + [(w.index(k, b), -1.0)], 0.0, 0.0)
        ir, _ = rb.add_to(ir, "flow", self.name,
                          "out of a at k-1 = w[k-1,a]; into b at k = w[k,b]")
        return lowered.with_(ir.mark_pass(self.name), transitions="edgeflow", edges=tuple(edges),
                             edge_block=f), None

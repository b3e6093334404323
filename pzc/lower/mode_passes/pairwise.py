"""Pass ``mode-pairwise-exclusion``: forbid mode transitions the graph does not allow.

Accepts: mode indicators w[k, m].
Produces: w[k-1, a] + w[k, b] <= 1 for k >= 1 and every ordered pair (a, b) without an
          edge a -> b, both reachable at their steps. At k = 0 the previous mode is the
          initial mode (a constant), which the indicator bounds already express
          (w[0, b] = 0 unless initial -> b is an edge).
Inverse: none needed (rows only).
The thesis's direct form (section 3.2.2.1); its LP relaxation is weak (w = 1/M
satisfies every row).
"""
from __future__ import annotations

from pzc.lower.rows import RowBuilder
from pzc.lower.chain import Lowered, Reduction


class ModePairwiseExclusion(Reduction):
    name = "mode-pairwise-exclusion"
    requires = ("indicators", "bounds")

    def apply(self, lowered: Lowered):
        task, w, bounds = lowered.task, lowered.layout.indicators, lowered.layout.bounds
        M = len(task.modes)
        succ = task.successors()
        forbidden = [(a, b) for a in range(M) for b in range(M) if b not in succ[a]]
        rb = RowBuilder()
        for k in range(1, task.steps):
            for a, b in forbidden:
                if a in bounds.reachable[k - 1] and b in bounds.reachable[k]:
                    rb.row([(w.index(k - 1, a), 1.0), (w.index(k, b), 1.0)], -float("inf"), 1.0)
        ir = lowered.ir
        if rb.n:
            ir, _ = rb.add_to(ir, "exclusion", self.name,
                              "w[k-1,a] + w[k,b] <= 1 for each forbidden a -> b")
        return lowered.with_(ir.mark_pass(self.name), transitions="pairwise"), None

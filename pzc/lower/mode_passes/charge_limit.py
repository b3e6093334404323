"""Pass ``mode-charge-limit``: at most K closings of the supply switch (eq 3.21).

Eq 3.21 as printed (sum_k w2(k)·w1(k+1) <= 1) counts only 0 V -> Vmax chargings and
leaves a loophole (re-charging from an intermediate level is free of the limit); the
intended constraint, used here and by ModeTask.closes_supply, counts every step whose
mode is a charge mode while the previous mode was not.

Accepts: mode indicators w and a transitions pass.
Produces: edge flow: sum_k sum_{j = (a, b), a not charge, b charge} f[k, j] <= K;
          pairwise:  continuous closing[k] >= 0 with
                         closing[k] >= sum_{charge m} w[k, m] - sum_{charge m} w[k-1, m]
                     (at k = 0 the previous mode is the initial mode, a constant) and
                     sum_k closing[k] <= K. closing may exceed the true count only where
                     that makes the row harder, so the limit is exact.
Inverse: none needed.
"""
from __future__ import annotations

import numpy as np

from pzc.lower.rows import RowBuilder
from pzc.lower.chain import Lowered, Reduction
from pzc.ir import VarKind


class ModeChargeLimit(Reduction):
    name = "mode-charge-limit"
    requires = ("indicators", "transitions")

    def apply(self, lowered: Lowered):
        task, ir, w = lowered.task, lowered.ir, lowered.layout.indicators
        K = task.charge_limit
        if K is None:
            return lowered, None
        N, M = task.steps, len(task.modes)
        charge = [m for m in range(M) if task.is_charge(m)]
        init_charge = task.is_charge(task.mode_index(task.initial_mode))
        rb, inf = RowBuilder(), float("inf")
        if lowered.layout.transitions == "edgeflow":
            f = lowered.layout.edge_block
            closing = [j for j, (a, b) in enumerate(lowered.layout.edges)
                       if task.closes_supply(a, b)]
            rb.row([(f.index(k, j), 1.0) for k in range(N) for j in closing], -inf, float(K))
            how = "edge flows into a charge mode from a non-charge mode"
        else:
            ir, cl = ir.add_vars("closing", (N,), VarKind.CONTINUOUS, 0.0, np.inf, self.name,
                                 note="closing[k] >= supply switch closed at step k")
            for k in range(N):
                terms = [(cl.index(k), 1.0)] + [(w.index(k, m), -1.0) for m in charge]
                if k == 0:
                    rb.row(terms, -float(init_charge), inf)
                else:
                    rb.row(terms + [(w.index(k - 1, m), 1.0) for m in charge], 0.0, inf)
            rb.row([(cl.index(k), 1.0) for k in range(N)], -inf, float(K))
            how = "closing[k] >= sum_charge w[k] - sum_charge w[k-1]"
        ir, _ = rb.add_to(ir, "charges", self.name, f"at most {K} closings of the supply switch")
        return lowered.with_(ir.mark_pass(self.name), charge_rows=how), None

"""Pass ``charge-limit`` (``mode-charge-limit`` on circuits): at most K closings of the
supply switch (``limit charges K``, eq 3.21).

Eq 3.21 as printed (sum_k w2(k)·w1(k+1) <= 1) counts only 0 V -> Vmax chargings and
leaves a loophole (re-charging from an intermediate level is free of the limit); the
intended constraint, used here and by SwitchedTask.closes_supply, counts every edge
whose attribute ``charges`` is set: on a circuit, entering a charge mode from another
kind; on a level circuit, every externally powered charging.

Accepts: mode indicators w and a transitions pass.
Produces: with edge indicators (edge flow's f; the transition indicators e, a lower
          bound of the true indicator, so the row still bounds the true count):
              sum_k sum_j charges[j]·f[k, j] <= K;
          without (pairwise exclusion on a circuit): continuous closing[k] >= 0 with
              closing[k] >= sum_{charge m} w[k, m] - sum_{charge m} w[k-1, m]
          (at k = 0 the previous mode is the initial mode, a constant) and
          sum_k closing[k] <= K. closing may exceed the true count only where that
          makes the row harder, so the limit is exact.
          Layout.charge_rows says which.
Inverse: none needed.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pzc.ir import VarKind
from pzc.lower.chain import BothKinds, Lowered
from pzc.lower.rows import RowBuilder, edge_weights


class ChargeLimit(BothKinds):
    names = ("charge-limit", "mode-charge-limit")
    requires = ("indicators", "transitions")

    def apply(self, lowered: Lowered):
        K = lowered.task.charge_limit
        if K is None:
            return lowered, None
        if lowered.layout.edge_block is not None:
            row = sp.csr_matrix(edge_weights(lowered, lambda d: d["charges"]).reshape(1, -1))
            ir, _ = lowered.ir.add_rows("charges", row, -np.inf, float(K), self.name, (1,),
                                        note=self._note(K))
            how = "edge indicators of the edges that close the supply"
        else:
            ir = self._closing_rows(lowered, K)
            how = "closing[k] >= sum_charge w[k] - sum_charge w[k-1]"
        return lowered.with_(ir.mark_pass(self.name), charge_rows=how), None

    def _note(self, K: int) -> str:
        return f"at most {K} {'chargings from the supply' if self.finite_state else 'closings of the supply switch'}"

    def _closing_rows(self, lowered: Lowered, K: int):
        task, ir, w = lowered.task, lowered.ir, lowered.layout.indicators
        N, M = task.steps, len(task.modes)
        charge = [m for m in range(M) if task.is_charge(m)]
        init_charge = task.is_charge(task.mode_index(task.initial_mode))
        ir, cl = ir.add_vars("closing", (N,), VarKind.CONTINUOUS, 0.0, np.inf, self.name,
                             note="closing[k] >= supply switch closed at step k")
        rb, inf = RowBuilder(), float("inf")
        for k in range(N):
            terms = [(cl.index(k), 1.0)] + [(w.index(k, m), -1.0) for m in charge]
            if k == 0:
                rb.row(terms, -float(init_charge), inf)
            else:
                rb.row(terms + [(w.index(k - 1, m), 1.0) for m in charge], 0.0, inf)
        rb.row([(cl.index(k), 1.0) for k in range(N)], -inf, float(K))
        ir, _ = rb.add_to(ir, "charges", self.name, self._note(K))
        return ir

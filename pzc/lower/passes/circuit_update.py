"""Pass ``circuit-update``: the circuit maps, eqs 3.16-3.17 for any number of nodes.

Accepts: mode indicators w, circuit state c, products p.
Produces: c(0) = sum_m (A_m c0 + b_m)·w[0, m]              (c(-1) = c0 is data)
          c(k) = sum_m (A_m p[k-1, m] + b_m·w[k, m])       for k = 1..N-1,
          linear in (w, p) because p[k-1, m] = w[k, m]·c(k-1).
Inverse: none needed (rows only).
"""
from __future__ import annotations

from pzc.lower.rows import RowBuilder
from pzc.lower.chain import Lowered, Reduction


class CircuitUpdate(Reduction):
    name = "circuit-update"
    requires = ("indicators", "circuit_state", "products")

    def apply(self, lowered: Lowered):
        task, layout = lowered.task, lowered.layout
        w, c, p = layout.indicators, layout.circuit_state, layout.products
        N, n = task.steps, task.n_nodes
        c0 = task.c0.astype(float)
        rb = RowBuilder()
        for k in range(N):
            for i in range(n):
                terms = [(c.index(k, i), 1.0)]
                for m, mode in enumerate(task.modes):
                    if k == 0:
                        terms.append((w.index(0, m), -float(mode.A[i] @ c0 + mode.b[i])))
                    else:
                        terms.append((w.index(k, m), -float(mode.b[i])))
                        terms += [(p.index(k - 1, m, j), -float(mode.A[i, j])) for j in range(n)]
                rb.row(terms, 0.0, 0.0)
        ir, _ = rb.add_to(lowered.ir, "update", self.name,
                          "c(k) = sum_m A_m p[k-1,m] + b_m w[k,m] (eqs 3.16-3.17)")
        return lowered.with_(ir.mark_pass(self.name)), None

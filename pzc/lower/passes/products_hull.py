"""Pass ``products-hull``: the disaggregated (convex-hull) form of w_m(k)·c(k-1).

Accepts: mode indicators w, circuit state c, Layout.bounds.
Produces: continuous p[k-1, m, i] = w[k, m]·c_i(k-1) for k = 1..N-1 with
              c(k-1) = sum_m p[k-1, m]                       (disaggregation)
              pre_lo[k, m]·w[k, m] <= p[k-1, m] <= pre_hi[k, m]·w[k, m]
              G_m p[k-1, m] <= h_m·w[k, m]                   (guards, exact)
              pre_q_lo[k, m]·w <= C·p[k-1, m] / max C <= pre_q_hi[k, m]·w
                                                             (stored charge, where it
                                                             cuts the mode's box)
          where [pre_lo, pre_hi][k, m] is the box of c(k-1) when mode m is active at k
          (pzc.task.bounds). For binary w this is exactly eq 3.19's product; its LP
          relaxation is the convex hull of the union of the mode boxes, never weaker
          than big-M with the same bounds. At k = 0, c(-1) = c0 is data: no products.
Requires: pre boxes that contain every reachable c(k-1) (ModeBounds guarantees it).
Inverse: none needed (p is implied by w and c).
"""
from __future__ import annotations

import numpy as np

from pzc.lower.rows import RowBuilder
from pzc.lower.passes.circuit_state import charge_weights, cuts_box
from pzc.lower.chain import Lowered, Reduction
from pzc.ir import VarKind


def product_box(bounds, N: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of shape (N-1, M, n) for p[k-1] = w[k]·c(k-1); 0 for unreachable modes."""
    lo = np.nan_to_num(bounds.pre_lo[1:N], nan=0.0)
    hi = np.nan_to_num(bounds.pre_hi[1:N], nan=0.0)
    return lo, hi


class HullProducts(Reduction):
    name = "products-hull"
    requires = ("indicators", "circuit_state", "bounds")

    def apply(self, lowered: Lowered):
        task, bounds = lowered.task, lowered.layout.bounds
        w, c = lowered.layout.indicators, lowered.layout.circuit_state
        N, M, n = task.steps, len(task.modes), task.n_nodes
        K = max(N - 1, 0)
        plo, phi = product_box(bounds, N)
        lb = np.minimum(plo, 0.0)
        ub = np.maximum(phi, 0.0)
        ir, p = lowered.ir.add_vars("p", (K, M, n), VarKind.CONTINUOUS, lb.ravel(), ub.ravel(),
                                    self.name, note="p[k-1,m,i] = w[k,m]·c_i(k-1)")
        agg, box, guard, charge = RowBuilder(), RowBuilder(), RowBuilder(), RowBuilder()
        W = charge_weights(task)
        cmax = float(np.max(task.capacitances)) if W is not None else 1.0
        inf = float("inf")
        for k in range(1, N):
            for i in range(n):
                agg.row([(p.index(k - 1, m, i), 1.0) for m in range(M)]
                        + [(c.index(k - 1, i), -1.0)], 0.0, 0.0)
            for m, mode in enumerate(task.modes):
                wi = w.index(k, m)
                for i in range(n):
                    pi = p.index(k - 1, m, i)
                    box.row([(pi, 1.0), (wi, -phi[k - 1, m, i])], -inf, 0.0)
                    box.row([(pi, 1.0), (wi, -plo[k - 1, m, i])], 0.0, inf)
                if W is not None and m in bounds.reachable[k]:
                    qlo = bounds.pre_q_lo[k, m] / cmax
                    qhi = bounds.pre_q_hi[k, m] / cmax
                    below, above = cuts_box(qlo, qhi, plo[k - 1, m], phi[k - 1, m], W)
                    terms = [(p.index(k - 1, m, i), W[i]) for i in range(n)]
                    if below:
                        charge.row(terms + [(wi, -qlo)], 0.0, inf)
                    if above:
                        charge.row(terms + [(wi, -qhi)], -inf, 0.0)
                for g, hg in zip(mode.G, mode.h):
                    guard.row([(p.index(k - 1, m, i), g[i]) for i in range(n)] + [(wi, -hg)],
                              -inf, 0.0)
        if agg.n:
            ir, _ = agg.add_to(ir, "disaggregation", self.name, "c(k-1) = sum_m p[k-1,m]")
            ir, _ = box.add_to(ir, "product_box", self.name,
                               "pre_lo·w <= p <= pre_hi·w (eq 3.19 bounds, per mode and step)")
        if charge.n:
            ir, _ = charge.add_to(ir, "product_charge", self.name,
                                  "pre_q_lo·w <= C·p / max C <= pre_q_hi·w")
        if guard.n:
            ir, _ = guard.add_to(ir, "guards", self.name, "G_m p[k-1,m] <= h_m w[k,m]")
        return lowered.with_(ir.mark_pass(self.name), products=p, product_box=(plo, phi),
                             formulation="hull"), None

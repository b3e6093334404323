"""Pass ``products-bigm``: eq 3.19's big-M linearisation of w_m(k)·c_i(k-1).

Accepts: mode indicators w, circuit state c (and its box), Layout.bounds.
Produces: continuous p[k-1, m, i] for k = 1..N-1 with the four rows of eq 3.19,
              m_p·w <= p <= M_p·w
              c_i(k-1) - M_x·(1 - w) <= p <= c_i(k-1) - m_x·(1 - w),
          and each guard row g of mode m as G_g c(k-1) <= h_g + M_g·(1 - w[k, m]).
          derived (``naive=False``): [m_p, M_p] is the box of c_i(k-1) when mode m is
              active at k and [m_x, M_x] the box of c_i(k-1), both from
              pzc.task.bounds (reachability over the mode graph and the horizon);
          naive (``naive=True``): m = Vmin, M = Vmax everywhere, as the thesis does
              (widened to the derived box should that ever exceed it);
          M_g = max over the box of G_g c - h_g (the row is dropped when <= 0).
          At k = 0, c(-1) = c0 is data: no products.
Requires: bounds that contain every reachable c(k-1) (ModeBounds guarantees it).
Inverse: none needed (p is implied by w and c).
"""
from __future__ import annotations

import numpy as np

from pzc.task.bounds import affine_box
from pzc.lower.passes.products_hull import product_box
from pzc.lower.rows import RowBuilder
from pzc.lower.passes.circuit_state import naive_box
from pzc.lower.chain import Lowered, Reduction
from pzc.ir import VarKind


class BigMProducts(Reduction):
    requires = ("indicators", "circuit_state", "state_box", "bounds")

    def __init__(self, naive: bool = False):
        self.naive = naive
        self.name = "products-naive" if naive else "products-bigm"

    def apply(self, lowered: Lowered):
        task, bounds = lowered.task, lowered.layout.bounds
        w, c = lowered.layout.indicators, lowered.layout.circuit_state
        xlo, xhi = lowered.layout.state_box
        N, M, n = task.steps, len(task.modes), task.n_nodes
        K = max(N - 1, 0)
        if self.naive:
            vlo, vhi = naive_box(bounds)
            plo, phi = np.broadcast_to(vlo, (K, M, n)).copy(), np.broadcast_to(vhi, (K, M, n)).copy()
        else:
            plo, phi = product_box(bounds, N)
        ir, p = lowered.ir.add_vars("p", (K, M, n), VarKind.CONTINUOUS,
                                    np.minimum(plo, 0.0).ravel(), np.maximum(phi, 0.0).ravel(),
                                    self.name, note="p[k-1,m,i] = w[k,m]·c_i(k-1)")
        rb, guard = RowBuilder(), RowBuilder()
        inf = float("inf")
        for k in range(1, N):
            mlo, mhi = xlo[k - 1], xhi[k - 1]
            for m, mode in enumerate(task.modes):
                wi = w.index(k, m)
                for i in range(n):
                    pi, xi = p.index(k - 1, m, i), c.index(k - 1, i)
                    rb.row([(pi, 1.0), (wi, -phi[k - 1, m, i])], -inf, 0.0)
                    rb.row([(pi, 1.0), (wi, -plo[k - 1, m, i])], 0.0, inf)
                    rb.row([(pi, 1.0), (xi, -1.0), (wi, -mlo[i])], -inf, -mlo[i])
                    rb.row([(pi, 1.0), (xi, -1.0), (wi, -mhi[i])], -mhi[i], inf)
                for g, hg in zip(mode.G, mode.h):
                    _, top = affine_box(g.reshape(1, -1), np.zeros(1), mlo, mhi)
                    Mg = float(top[0]) - float(hg)
                    if Mg > 0:
                        guard.row([(c.index(k - 1, i), g[i]) for i in range(n)] + [(wi, Mg)],
                                  -inf, float(hg) + Mg)
        if rb.n:
            ir, _ = rb.add_to(ir, "bigm", self.name,
                              "eq 3.19: m w <= p <= M w, x - M(1-w) <= p <= x - m(1-w)")
        if guard.n:
            ir, _ = guard.add_to(ir, "guards", self.name, "G_g c(k-1) <= h_g + M_g (1 - w)")
        return lowered.with_(ir.mark_pass(self.name), products=p, product_box=(plo, phi),
                             formulation="naive" if self.naive else "bigm"), None

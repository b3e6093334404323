"""Pass ``circuit-state``: continuous node voltages c[k, i] for k = 0..N-1.

Accepts: layout "bounds".
Produces: c[k, i] with bounds lo_k <= c(k) <= hi_k from the reachability analysis
          (pzc.compiler.bounds), or the thesis's [Vmin, Vmax] per node when the products
          are formulated "naive". c(-1) = c0 is data, not a variable.
"""
from __future__ import annotations

import numpy as np

from pzc.compiler.passes.base import Lowered
from pzc.ir import VarKind


def naive_box(bounds) -> tuple[np.ndarray, np.ndarray]:
    """[Vmin, Vmax] per node (eq 3.19's m and M), widened to the derived box if that ever
    leaves it (so even the naive formulation never cuts off a legal trajectory)."""
    return (np.minimum(bounds.naive_lo, bounds.lo.min(axis=0)),
            np.maximum(bounds.naive_hi, bounds.hi.max(axis=0)))


class CircuitState:
    name = "circuit-state"

    def __init__(self, naive: bool = False):
        self.naive = naive

    def apply(self, lowered: Lowered) -> Lowered:
        task, bounds = lowered.task, lowered.layout["bounds"]
        N, n = task.steps, task.n_nodes
        if self.naive:
            vlo, vhi = naive_box(bounds)
            lo, hi = np.tile(vlo, (N, 1)), np.tile(vhi, (N, 1))
        else:
            lo, hi = bounds.lo.copy(), bounds.hi.copy()
        ir, c = lowered.ir.add_vars("c", (N, n), VarKind.CONTINUOUS, lo.ravel(), hi.ravel(),
                                    self.name, note="c[k,i] = voltage of node i in step k")
        return lowered.with_(ir.mark_pass(self.name), state=c, state_box=(lo, hi))

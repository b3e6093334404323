"""Pass ``circuit-state``: continuous node voltages c[k, i] for k = 0..N-1.

Accepts: Layout.bounds.
Produces: c[k, i] with bounds lo_k <= c(k) <= hi_k from the reachability analysis
          (pzc.task.bounds), or the thesis's [Vmin, Vmax] per node when the products
          are formulated "naive". c(-1) = c0 is data, not a variable.
          Derived bounds also give charge rows q_lo[k] <= C·c(k) <= q_hi[k] (the stored
          charge, C the node capacitances, written divided by max C so the row is in
          volts), added where they cut the box: under a charge limit they say e.g.
          u + us <= Vs, which the box [0, Vs] x [0, ...] does not.
          Sets Layout.circuit_state (in volts: the scaling pass leaves it unscaled).
Inverse: the circuit state c(0..N-1) as the MILP computed it (Solution.state).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from pzc.lower.rows import RowBuilder
from pzc.lower.chain import Lowered, Reduction, has_values
from pzc.ir import VarKind


def charge_weights(task) -> np.ndarray | None:
    """Capacitances divided by the largest one (None when there is no usable charge row)."""
    C = np.asarray(task.capacitances, float)
    if C.size == 0 or not np.all(np.isfinite(C)) or np.any(C < 0) or C.max() <= 0:
        return None
    return C / C.max()


def cuts_box(qlo: float, qhi: float, lo, hi, C) -> tuple[bool, bool]:
    """Does the charge range cut the box from below / above (in units of C·c)?"""
    eps = 1e-9 * max(1.0, float(np.abs(C @ hi)), float(np.abs(C @ lo)))
    return bool(qlo > C @ lo + eps), bool(qhi < C @ hi - eps)


def naive_box(bounds) -> tuple[np.ndarray, np.ndarray]:
    """[Vmin, Vmax] per node (eq 3.19's m and M), widened to the derived box if that ever
    leaves it (so even the naive formulation never cuts off a legal trajectory)."""
    return (np.minimum(bounds.naive_lo, bounds.lo.min(axis=0)),
            np.maximum(bounds.naive_hi, bounds.hi.max(axis=0)))


class CircuitState(Reduction):
    name = "circuit-state"
    requires = ("bounds",)

    def __init__(self, naive: bool = False):
        self.naive = naive

    def apply(self, lowered: Lowered):
        task, bounds = lowered.task, lowered.layout.bounds
        N, n = task.steps, task.n_nodes
        if self.naive:
            vlo, vhi = naive_box(bounds)
            lo, hi = np.tile(vlo, (N, 1)), np.tile(vhi, (N, 1))
        else:
            lo, hi = bounds.lo.copy(), bounds.hi.copy()
        ir, c = lowered.ir.add_vars("c", (N, n), VarKind.CONTINUOUS, lo.ravel(), hi.ravel(),
                                    self.name, note="c[k,i] = voltage of node i in step k")
        W = charge_weights(task)
        if not self.naive and W is not None:
            scale = float(np.max(task.capacitances))
            rb, inf = RowBuilder(), float("inf")
            for k in range(N):
                qlo, qhi = bounds.q_lo[k] / scale, bounds.q_hi[k] / scale
                below, above = cuts_box(qlo, qhi, lo[k], hi[k], W)
                if below or above:
                    rb.row([(c.index(k, i), W[i]) for i in range(n)],
                           qlo if below else -inf, qhi if above else inf)
            if rb.n:
                ir, _ = rb.add_to(ir, "charge", self.name,
                                  "q_lo[k] <= C·c(k) / max C <= q_hi[k] (stored charge)")
        return lowered.with_(ir.mark_pass(self.name), circuit_state=c, state_box=(lo, hi)), c

    def invert(self, solution, c):
        if not has_values(solution):
            return solution
        return replace(solution, state=np.asarray(solution.x)[c.slice].reshape(c.shape))

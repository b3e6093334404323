"""Pass ``pairwise-exclusion``: forbid transitions the circuit does not allow.

Accepts: level indicators z[k, l].
Produces: for every step k and every ordered pair (a, b) without an edge a -> b,
          z[k-1, a] + z[k, b] <= 1; at k = 0 the previous level is the initial level,
          so z[0, b] is fixed to 0 when initial -> b is not an edge.
Inverse: none needed (no new columns).
This is the thesis's direct formulation; its LP relaxation is weak (z = 1/2 satisfies
every row). It is the measured default all the same (pzc.lower.levels.LoweringOptions:
pairwise for both kinds of circuit); ``edge-flow`` is the alternative.
"""
from __future__ import annotations

import numpy as np

from pzc.lower.chain import Lowered, Reduction
from pzc.lower.rows import selector
from pzc.ir import VarKind


class PairwiseExclusion(Reduction):
    name = "pairwise-exclusion"
    requires = ("indicators",)

    def apply(self, lowered: Lowered):
        task, ir, z = lowered.task, lowered.ir, lowered.layout.indicators
        L, N = len(task.modes), task.steps
        allowed = {(a, b) for a, b, _ in task.edges()}
        forbidden = [(a, b) for a in range(L) for b in range(L) if (a, b) not in allowed]
        ub = ir.ub.copy()
        init = task.mode_index(task.initial_mode)
        for a, b in forbidden:
            if a == init:
                ub[z.index(0, b)] = 0.0
        ir = ir.with_bounds(ir.lb, ub)
        if forbidden and N > 1:
            fa, fb = np.array(forbidden).T
            Z = z.grid()
            rows = np.repeat(np.arange((N - 1) * len(forbidden)), 2)
            cols = np.stack([Z[:-1, fa].ravel(), Z[1:, fb].ravel()], axis=1).ravel()
            M = selector(ir.n_vars, rows, cols, np.ones(rows.size))
            ir, _ = ir.add_rows("exclusion", M, -np.inf, 1.0, self.name, (N - 1, len(forbidden)),
                                note="z[k-1,a] + z[k,b] <= 1 for each forbidden a -> b")
        return lowered.with_(ir.mark_pass(self.name), transitions="pairwise"), None


def _weighted(task, d: dict) -> bool:
    """Does taking this edge enter the objective or the charge limit? Only those edges
    need an indicator (a drain under `minimize energy` costs nothing)."""
    if task.objective == "energy" and d["energy_J"] > 0:
        return True
    if task.objective == "switches" and d["switch"]:
        return True
    return task.charge_limit is not None and bool(d["charges"])


class TransitionIndicators(Reduction):
    """Pass ``transition-indicators``: linearise the product z[k-1, a]·z[k, b].

    Accepts: level indicators (and pairwise exclusion for legality).
    Produces: continuous e[k, j] in [0, 1] for each edge j the objective or the charge
              limit weighs,
              e >= z[k-1, a] + z[k, b] - 1 (the lower half of the standard product
              linearisation; a minimised nonnegative cost drives e to the product).
              At k = 0 the previous level is the initial level (a constant).
    Requires: every objective or limit over e to be nondecreasing in e.
    Inverse: none needed (e is implied by z at an optimum).
    """

    name = "transition-indicators"
    requires = ("indicators",)

    def apply(self, lowered: Lowered):
        task, ir, z = lowered.task, lowered.ir, lowered.layout.indicators
        N = task.steps
        init = task.mode_index(task.initial_mode)
        edges = [(a, b, d) for a, b, d in task.edges() if _weighted(task, d)]
        ir, e = ir.add_vars("e", (N, len(edges)), VarKind.CONTINUOUS, 0.0, 1.0, self.name,
                            note="e[k,j] >= indicator of taking edge j into step k")
        if edges:
            src = np.array([a for a, _, _ in edges])
            dst = np.array([b for _, b, _ in edges])
            Z, R = z.grid(), np.arange(N * len(edges)).reshape(N, len(edges))
            rows = np.concatenate([R.ravel(), R.ravel(), R[1:].ravel()])
            cols = np.concatenate([e.grid().ravel(), Z[:, dst].ravel(), Z[:-1, src].ravel()])
            vals = np.concatenate([np.ones(R.size), -np.ones(R.size), -np.ones(R[1:].size)])
            lo = np.full((N, len(edges)), -1.0)
            lo[0] = np.where(src == init, 0.0, -np.inf)  # z[-1] is the initial level
            M = selector(ir.n_vars, rows, cols, vals)
            ir, _ = ir.add_rows("product", M, lo.ravel(), np.inf, self.name, (N, len(edges)),
                                note="e[k,j] - z[k-1,a] - z[k,b] >= -1")
        return lowered.with_(ir.mark_pass(self.name), edges=tuple(edges), edge_block=e), None

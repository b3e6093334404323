"""Pass ``pairwise-exclusion`` (``mode-pairwise-exclusion`` on circuits): forbid the
transitions the mode graph does not allow.

Accepts: mode indicators w[k, m].
Produces: w[k-1, a] + w[k, b] <= 1 for k >= 1 and every ordered pair (a, b) without an
          edge a -> b; at k = 0 the previous mode is the initial mode (a constant), so
          w[0, b] is 0 unless initial -> b is an edge (the indicator pass's
          reachability fixing already says so; the bound is set here all the same).
          Circuits write a row only where both ends are reachable at their steps;
          finite-state tasks write every pair as one (N-1, pairs) grid (the Case-1 IR,
          pinned by the goldens: a row with an unreachable end is redundant there).
Inverse: none needed (no new columns).
The thesis's direct form (section 3.2.2.1); its LP relaxation is weak (w = 1/M
satisfies every row). It is the measured default all the same
(:class:`pzc.lower.options.LoweringOptions`: pairwise for both kinds); ``edge-flow`` is
the alternative.
"""
from __future__ import annotations

import numpy as np

from pzc.ir import VarKind
from pzc.lower.chain import BothKinds, Lowered, Reduction
from pzc.lower.passes.mode_indicators import reachable_modes
from pzc.lower.rows import selector


class PairwiseExclusion(BothKinds):
    names = ("pairwise-exclusion", "mode-pairwise-exclusion")
    requires = ("indicators",)

    def apply(self, lowered: Lowered):
        task, ir, w = lowered.task, lowered.ir, lowered.layout.indicators
        M, N = len(task.modes), task.steps
        succ = task.successors()
        forbidden = [(a, b) for a in range(M) for b in range(M) if b not in succ[a]]
        init = task.mode_index(task.initial_mode)
        ub = ir.ub.copy()
        for a, b in forbidden:
            if a == init:
                ub[w.index(0, b)] = 0.0
        ir = ir.with_bounds(ir.lb, ub)
        rows = self._rows(lowered, forbidden)
        if rows:
            k, a, b = np.array(rows).T
            W = w.grid()
            cols = np.stack([W[k - 1, a], W[k, b]], axis=1).ravel()
            A = selector(ir.n_vars, np.repeat(np.arange(len(rows)), 2), cols, np.ones(cols.size))
            shape = (N - 1, len(forbidden)) if self.finite_state else (len(rows),)
            ir, _ = ir.add_rows("exclusion", A, -np.inf, 1.0, self.name, shape,
                                note=f"{w.name}[k-1,a] + {w.name}[k,b] <= 1 for each forbidden a -> b")
        return lowered.with_(ir.mark_pass(self.name), transitions="pairwise"), None

    def _rows(self, lowered: Lowered, forbidden) -> list[tuple[int, int, int]]:
        """(k, a, b) of each exclusion row, step by step."""
        N = lowered.task.steps
        if self.finite_state:
            return [(k, a, b) for k in range(1, N) for a, b in forbidden]
        reach = reachable_modes(lowered)
        return [(k, a, b) for k in range(1, N) for a, b in forbidden
                if a in reach[k - 1] and b in reach[k]]


def weighted(task, a: int, b: int, d: dict) -> bool:
    """Does taking this edge enter the objective or the charge limit? Only those edges
    need an indicator (a drain under `minimize energy` costs nothing)."""
    from pzc.lower.passes.objective_energy import edge_energy

    if task.objective == "energy" and edge_energy(task, a, b, d) > 0:
        return True
    if task.objective == "switches" and d["switch"]:
        return True
    return task.charge_limit is not None and bool(d["charges"])


class TransitionIndicators(Reduction):
    """Pass ``transition-indicators``: linearise the product z[k-1, a]·z[k, b] (finite-state
    tasks, whose step costs are all on the edges).

    Accepts: mode indicators (and pairwise exclusion for legality).
    Produces: continuous e[k, j] in [0, 1] for each edge j the objective or the charge
              limit weighs,
              e >= z[k-1, a] + z[k, b] - 1 (the lower half of the standard product
              linearisation; a minimised nonnegative cost drives e to the product).
              At k = 0 the previous level is the initial level (a constant).
    Requires: every objective or limit over e to be nondecreasing in e (the switches
              and energy objectives refuse a maximised or negative weight over e).
    Inverse: none needed (e is implied by z at an optimum).
    """

    name = "transition-indicators"
    requires = ("indicators",)

    def apply(self, lowered: Lowered):
        task, ir, z = lowered.task, lowered.ir, lowered.layout.indicators
        N = task.steps
        init = task.mode_index(task.initial_mode)
        edges = [(a, b, d) for a, b, d in task.edges() if weighted(task, a, b, d)]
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

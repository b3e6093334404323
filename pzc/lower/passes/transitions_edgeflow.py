"""Pass ``edge-flow`` (``mode-edge-flow`` on circuits): the mode sequence as a path in
the time-expanded mode graph.

Accepts: mode indicators w[k, m].
Produces: binaries f[k, j] for every edge j = (a, b) of the mode graph (holds and
          self-loops included) into step k, with flow conservation
              sum_{j out of a} f[k, j] = w[k-1, a]   (k >= 1; at k = 0: 1 for the
                                                     initial mode, 0 otherwise)
              sum_{j into b}  f[k, j] = w[k, b].
          With binary w the flows are integral (a network matrix), so f[k, j] is
          exactly the indicator of taking edge j into step k: the objectives and the
          charge limit use it directly. The flows are declared binary all the same:
          that changes no solution, but lets HiGHS see an integral objective (measured
          4-9x faster on the thesis 5.2 study, docs/performance.md). On circuits f[k, j]
          is fixed to 0 when a is not reachable at k-1 or b not at k; finite-state tasks
          keep every f in [0, 1] (the Case-1 IR, pinned by the goldens).
Inverse: none needed (the flows are implied by w).
"""
from __future__ import annotations

import numpy as np

from pzc.ir import VarKind
from pzc.lower.chain import BothKinds, Lowered
from pzc.lower.passes.mode_indicators import reachable_modes
from pzc.lower.rows import selector


class EdgeFlow(BothKinds):
    names = ("edge-flow", "mode-edge-flow")
    requires = ("indicators",)

    def apply(self, lowered: Lowered):
        task, ir, w = lowered.task, lowered.ir, lowered.layout.indicators
        N, M = task.steps, len(task.modes)
        edges = task.edges()
        init = task.mode_index(task.initial_mode)
        ir, f = ir.add_vars("f", (N, len(edges)), VarKind.BINARY, 0.0,
                            self._flow_bounds(lowered, edges).ravel(), self.name,
                            note="f[k,j] = 1 when edge j is taken into step k")
        src = np.array([a for a, _, _ in edges])
        dst = np.array([b for _, b, _ in edges])
        base = (2 * M * np.arange(N))[:, None]  # rows of step k: 2M of them, out then in
        Wg = w.grid()
        rows = np.concatenate([(base + src).ravel(), (base + M + dst).ravel(),
                               (base[1:] + np.arange(M)).ravel(), (base + M + np.arange(M)).ravel()])
        cols = np.concatenate([f.grid().ravel(), f.grid().ravel(), Wg[:-1].ravel(), Wg.ravel()])
        vals = np.concatenate([np.ones(2 * f.size), -np.ones((N - 1) * M), -np.ones(N * M)])
        A = selector(ir.n_vars, rows, cols, vals)
        rhs = np.zeros(2 * M * N)
        rhs[init] = 1.0  # at k = 0 the flow leaves the initial mode
        shape = (N, 2, M) if self.finite_state else (2 * M * N,)
        ir, _ = ir.add_rows("flow", A, rhs, rhs, self.name, shape,
                            note=f"out of a at k-1 = {w.name}[k-1,a]; into b at k = {w.name}[k,b]")
        return lowered.with_(ir.mark_pass(self.name), transitions="edgeflow", edges=tuple(edges),
                             edge_block=f), None

    def _flow_bounds(self, lowered: Lowered, edges) -> np.ndarray:
        """(N, edges) upper bounds of f: 0 where an end is unreachable (circuits)."""
        task = lowered.task
        if self.finite_state:
            return np.ones((task.steps, len(edges)))
        reach = reachable_modes(lowered)
        prev = [frozenset({task.mode_index(task.initial_mode)})] + list(reach[:-1])
        return np.array([[float(a in prev[k] and b in reach[k]) for a, b, _ in edges]
                         for k in range(task.steps)]).reshape(task.steps, len(edges))

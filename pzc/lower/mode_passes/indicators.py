"""Pass ``mode-indicators``: one binary per (step, mode), exactly one mode per step.

Accepts: a ModeTask and an empty IR; Layout.bounds (ModeBounds).
Produces: binaries w[k, m] (k = 0..N-1) with sum_m w[k, m] = 1 (eq 3.18); the IR
          declares w as its one-hot decision columns (``Structure.one_hot``).
Tightens: w[k, m] is fixed to 0 when mode m is not reachable at step k (BFS layers of
          the mode graph from the initial mode, pruned by guards; pzc.task.bounds).
Inverse: the mode index per step, argmax_m w[k, m] (unless the solver gave it).
"""
from __future__ import annotations

import numpy as np

from pzc.lower.chain import Lowered, Reduction, decode_sequence
from pzc.lower.rows import selector
from pzc.task.switched import ModeTask
from pzc.ir import VarKind


class ModeIndicators(Reduction):
    name = "mode-indicators"
    requires = ("bounds",)

    def refusal(self, lowered: Lowered) -> str:
        if not isinstance(lowered.task, ModeTask):
            return "it needs a ModeTask (a circuit with nodes and modes)"
        return super().refusal(lowered)

    def apply(self, lowered: Lowered):
        task, bounds = lowered.task, lowered.layout.bounds
        N, M = task.steps, len(task.modes)
        ub = np.zeros((N, M))
        for k, reach in enumerate(bounds.reachable):
            ub[k, sorted(reach)] = 1.0
        ir, w = lowered.ir.add_vars("w", (N, M), VarKind.BINARY, 0.0, ub.ravel(), self.name,
                                    note="w[k,m] = 1 when mode m is active in step k")
        rows = np.repeat(np.arange(N), M)
        one = selector(ir.n_vars, rows, w.start + np.arange(N * M), np.ones(N * M))
        ir, _ = ir.add_rows("one_mode", one, 1.0, 1.0, self.name, (N,),
                            note="sum_m w[k,m] = 1 (eq 3.18)")
        ir = ir.with_structure(one_hot=w)
        return lowered.with_(ir.mark_pass(self.name), indicators=w), w

    def invert(self, solution, w):
        return decode_sequence(solution, w)

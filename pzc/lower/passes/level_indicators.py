"""Pass ``level-indicators``: one binary per (step, level), exactly one level per step.

Accepts: a finite-state SwitchedTask and an empty IR.
Produces: binaries z[k, l] (k = 0..N-1, l over the circuit's levels) with
          sum_l z[k, l] = 1; the plant input is u(k) = sum_l V_l z[k, l].
          The IR declares z as its one-hot decision columns (``Structure.one_hot``).
Tightens: z[k, l] is fixed to 0 when level l cannot be reached from the initial level
          in k + 1 switch actions (breadth-first distance on the automaton).
Inverse: the level index per step, argmax_l z[k, l] (unless the solver gave it).
"""
from __future__ import annotations

import networkx as nx
import numpy as np

from pzc.lower.chain import Lowered, Reduction, decode_sequence
from pzc.lower.rows import selector
from pzc.ir import VarKind


class LevelIndicators(Reduction):
    name = "level-indicators"

    def refusal(self, lowered: Lowered) -> str:
        if not lowered.task.is_finite_state:
            return "it needs a finite-state task (a circuit with fixed levels)"
        return "" if lowered.layout.indicators is None else "the model has indicators already"

    def apply(self, lowered: Lowered):
        task = lowered.task
        N, L = task.steps, len(task.modes)
        dist = nx.single_source_shortest_path_length(task.graph, task.initial_mode)
        ub = np.zeros((N, L))
        for l, level in enumerate(task.mode_names):
            first = dist.get(level, N + 1)  # step index from which level l is reachable
            ub[max(first - 1, 0):, l] = 1.0
        ir, z = lowered.ir.add_vars("z", (N, L), VarKind.BINARY, 0.0, ub.ravel(), self.name,
                                    note="z[k,l] = 1 when the circuit is at level l in step k")
        rows = np.repeat(np.arange(N), L)
        cols = z.start + np.arange(N * L)
        one_hot = selector(ir.n_vars, rows, cols, np.ones(N * L))
        ir, _ = ir.add_rows("one_level", one_hot, 1.0, 1.0, self.name, (N,),
                            note="sum_l z[k,l] = 1")
        ir = ir.with_structure(one_hot=z)
        return lowered.with_(ir.mark_pass(self.name), indicators=z), z

    def invert(self, solution, z):
        return decode_sequence(solution, z)

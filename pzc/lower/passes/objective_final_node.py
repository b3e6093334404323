"""Pass ``mode-final-objective``: maximise (or minimise) a node's voltage at the last step.

Accepts: circuit state c; a SwitchedTask with objective "final" and objective_node.
Produces: objective c[N-1, objective_node] with the IR sense set from task.sense
          (eq 3.20: maximise the final storage voltage u_s(n)). In volts.
Inverse: none needed.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from pzc.lower.chain import Lowered, Reduction


class FinalNodeObjective(Reduction):
    name = "mode-final-objective"
    requires = ("circuit_state",)

    def refusal(self, lowered: Lowered) -> str:
        if lowered.task.objective_node is None:
            return f"task {lowered.task.name!r}: objective 'final' needs objective_node"
        return super().refusal(lowered)

    def apply(self, lowered: Lowered):
        task, ir, c = lowered.task, lowered.ir, lowered.layout.circuit_state
        coef = np.zeros(ir.n_vars)
        coef[c.index(task.steps - 1, int(task.objective_node))] = 1.0
        ir = replace(ir.add_objective(coef), sense="max" if task.sense == "maximize" else "min")
        return lowered.with_(ir.mark_pass(self.name), objective_unit="V"), None

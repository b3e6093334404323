"""Pass ``mode-final-objective``: maximise (or minimise) a node's voltage at the last step.

Accepts: circuit state c; a ModeTask with objective "final" and objective_node.
Produces: objective c[N-1, objective_node] with the IR sense set from task.sense
          (eq 3.20: maximise the final storage voltage u_s(n)). In volts.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from pzc.lower.passes.base import Lowered


class ModeFinalObjective:
    name = "mode-final-objective"

    def apply(self, lowered: Lowered) -> Lowered:
        task, ir, c = lowered.task, lowered.ir, lowered.layout["state"]
        if task.objective_node is None:
            raise ValueError(f"task {task.name!r}: objective 'final' needs objective_node")
        coef = np.zeros(ir.n_vars)
        coef[c.index(task.steps - 1, int(task.objective_node))] = 1.0
        ir = replace(ir.add_objective(coef), sense="max" if task.sense == "maximize" else "min")
        return lowered.with_(ir.mark_pass(self.name), objective_unit="V")

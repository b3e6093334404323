"""Passes ``energy-objective`` and ``switches-objective``.

energy (eqs 2.5 + 2.6 with pzc's convention, see pzc.compiler.automaton): the supply
energy of every edge taken, sum_k sum_j energy_J[j] e[k, j], plus the holding loss
sum_k sum_l V_l²/R·Ts z[k, l]. In joules; the scaling pass rescales it.
switches: the number of level changes, sum_k sum_j switch[j] e[k, j].
Accepts: level indicators and a transitions pass (layout "edges", "edge_block").
"""
from __future__ import annotations

import numpy as np

from pzc.compiler.passes.base import Lowered


def _edge_weights(lowered: Lowered, key: str) -> np.ndarray:
    ir, e = lowered.ir, lowered.layout["edge_block"]
    N = lowered.task.steps
    w = np.array([float(d[key]) for _, _, d in lowered.layout["edges"]])
    c = np.zeros(ir.n_vars)
    c[e.slice] = np.tile(w, N)
    return c


class EnergyObjective:
    name = "energy-objective"

    def apply(self, lowered: Lowered) -> Lowered:
        task, ir, z = lowered.task, lowered.ir, lowered.layout["levels"]
        c = _edge_weights(lowered, "energy_J")
        hold = np.array([task.graph.nodes[lv]["hold_J"] for lv in task.levels])
        c[z.slice] += np.tile(hold, task.steps)
        return lowered.with_(ir.add_objective(c).mark_pass(self.name), objective_unit="J")


class SwitchesObjective:
    name = "switches-objective"

    def apply(self, lowered: Lowered) -> Lowered:
        c = _edge_weights(lowered, "switch")
        return lowered.with_(lowered.ir.add_objective(c).mark_pass(self.name),
                             objective_unit="switches")

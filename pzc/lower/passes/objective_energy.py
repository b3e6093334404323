"""Pass ``energy-objective`` (``mode-energy-objective`` on circuits): the supply energy.

Entering mode b from mode a at step k costs (:meth:`SwitchedTask.step_energy`)

    e_ab + W_b · terms(c(k-1)) + hold_b

the edge constant ``energy_J``, the state part of the energy convention (W = C·Vs and
terms = Vs - c for "drawn"; W = C and Vs² - c² for eq 3.12, "quadratic") and the hold
against leakage (eq 3.13, Vs²/R·Ts per supplied leaky node; eq 2.6 on a level).

Accepts: mode indicators w; the edge indicators (Layout.edges, edge_block) where an
         edge constant is not 0; the products p on circuits with a supplied mode.
Produces: the objective, in joules (the scaling pass rescales it):
          edge constants  sum_k sum_j e_j·e[k, j]       (e or f, the edge indicators)
          holds           sum_k sum_m hold_m·w[k, m]
          state part      circuits ("drawn" only, linear because p = w·c(k-1)):
                              sum_m sum_{i supplied in m} C_i·Vs·(Vs·w[k, m] - p[k-1, m, i]),
                          with c(-1) = c0 data at k = 0: C_i·Vs·(Vs - c0_i)·w[0, m];
                          finite-state tasks: c(k-1) = b_a is fixed by the previous
                          mode, so W_b·terms(b_a) folds into the edge constant
                          (:func:`edge_energy`, any convention), and at k = 0 the
                          difference to terms(c0) goes on w[0, b]. A level task puts
                          everything in the edge constants already (W = 0).
          The thesis's eq 3.12 on a circuit is concave in c(k-1) and refused before
          this pass runs (pzc.lower.driver.NotLinearisable).
Requires: nonnegative weights over the transition indicators e (a lower bound of the
          edge indicator that a minimised cost drives to it).
Inverse: none needed (the scaling pass brings the objective back to joules).
"""
from __future__ import annotations

import numpy as np

from pzc.lower.chain import BothKinds, Lowered
from pzc.lower.rows import edge_weights


def edge_energy(task, a: int, b: int, d: dict) -> float:
    """The constant part of the step energy of edge a -> b (attributes ``d``): e_ab, plus
    W_b·terms(b_a) on a finite-state task, where c(k-1) = b_a (k >= 1)."""
    return float(d["energy_J"]) + _state_part(task, a, b)


def _state_part(task, a: int, b: int) -> float:
    return task.charge_energy(b, task.modes[a].b) if task.is_finite_state else 0.0


class EnergyObjective(BothKinds):
    names = ("energy-objective", "mode-energy-objective")
    requires = ("indicators",)

    def refusal(self, lowered: Lowered) -> str:
        why = super().refusal(lowered)
        layout = lowered.layout
        if why or layout.edge_block is not None:
            if not why and layout.transitions == "pairwise" and min(
                    self._constants(lowered, layout.edges), default=0.0) < 0:
                return "a negative edge energy over the transition indicators e (lower bounds) needs edge-flow"
            return why
        if any(self._constants(lowered, lowered.task.edges())):
            return "its edge constants need edge indicators (transition-indicators or edge-flow)"
        if not self.finite_state and lowered.layout.products is None:
            return "it needs Layout.products (set by products-*)"
        return ""

    def apply(self, lowered: Lowered):
        task, ir, w = lowered.task, lowered.ir, lowered.layout.indicators
        coef = np.zeros(ir.n_vars)
        if lowered.layout.edge_block is not None:
            coef += edge_weights(lowered, self._constants(lowered, lowered.layout.edges))
        if self.finite_state:
            coef[w.slice] += np.tile(task.hold_energies(), task.steps)
            coef[w.start:w.start + len(task.modes)] += self._first_step_correction(task)
        else:
            self._circuit_terms(lowered, coef)
        ir = ir.add_objective(coef)
        return lowered.with_(ir.mark_pass(self.name), objective_unit="J"), None

    def _constants(self, lowered: Lowered, edges) -> list[float]:
        """The per-edge constant: e_ab, plus W_b·terms(b_a) on finite-state tasks."""
        task = lowered.task
        return [edge_energy(task, a, b, d) for a, b, d in edges]

    @staticmethod
    def _first_step_correction(task) -> np.ndarray:
        """Per mode b: W_b·(terms(c0) - terms(b_init)), the folded state part at k = 0
        made exact (0 when c0 is the initial mode's value, as on every level task)."""
        init = task.modes[task.mode_index(task.initial_mode)].b
        return np.array([task.charge_energy(b, task.c0) - task.charge_energy(b, init)
                         for b in range(len(task.modes))])

    @staticmethod
    def _circuit_terms(lowered: Lowered, coef: np.ndarray) -> None:
        """Holds and the drawn energy W[m, i]·(Vs·w - p_i) per step (W = C_i·Vs)."""
        task, w, p = lowered.task, lowered.layout.indicators, lowered.layout.products
        vs, c0, W = float(task.supply), task.c0.astype(float), task.energy_weights()
        hold = task.hold_energies()
        for k in range(task.steps):
            for m, mode in enumerate(task.modes):
                coef[w.index(k, m)] += hold[m]
                for i in mode.supplied:
                    if k == 0:
                        coef[w.index(0, m)] += W[m, i] * task.energy_terms(c0[i])
                    else:
                        coef[w.index(k, m)] += W[m, i] * vs
                        coef[p.index(k - 1, m, i)] -= W[m, i]

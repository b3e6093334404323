"""Pass ``mode-energy-objective``: supply energy drawn from a constant-voltage supply.

Accepts: mode indicators w, products p; a ModeTask with energy_convention "drawn".
Produces: the objective (minimise, joules)
              sum_k sum_m sum_{i supplied in m} C_i·Vs·(Vs·w[k, m] - p[k-1, m, i])
          i.e. C_i·Vs·(Vs - c_i(k-1)) whenever mode m is entered (ModeTask.step_energy);
          at k = 0 the previous state is c0, so the term is C_i·Vs·(Vs - c0_i)·w[0, m];
          plus the hold against leakage, hold_J[m]·w[k, m] (eq 3.13, ModeTask.hold_energies).
          Linear because p = w·c(k-1). The thesis's eq 3.12 (C·(Vs² - c(k-1)²)) is
          concave in c(k-1) and is refused before this pass runs (NotLinearisable).
Inverse: none needed (the scaling pass brings the objective back to joules).
"""
from __future__ import annotations

import numpy as np

from pzc.lower.chain import Lowered, Reduction


class ModeEnergyObjective(Reduction):
    name = "mode-energy-objective"
    requires = ("indicators", "products")

    def apply(self, lowered: Lowered):
        task, ir = lowered.task, lowered.ir
        w, p = lowered.layout.indicators, lowered.layout.products
        # drawn energy W[m, i]·(Vs·w - p_i) per step (ModeTask.energy_weights; W = C_i·Vs)
        vs, c0, W = float(task.supply), task.c0.astype(float), task.energy_weights()
        coef, hold = np.zeros(ir.n_vars), task.hold_energies()
        for k in range(task.steps):
            for m, mode in enumerate(task.modes):
                coef[w.index(k, m)] += hold[m]
                for i in mode.supplied:
                    if k == 0:
                        coef[w.index(0, m)] += W[m, i] * task.energy_terms(c0[i])
                    else:
                        coef[w.index(k, m)] += W[m, i] * vs
                        coef[p.index(k - 1, m, i)] -= W[m, i]
        ir = ir.add_objective(coef)
        return lowered.with_(ir.mark_pass(self.name), objective_unit="J"), None

"""Pass ``scenario-box``: the final boxes once more for every worst-case system (eq 2.14).

Accepts: level indicators (the plant input per step, ``input_columns``).
Produces: for each Scenario j and final line i with a finite tolerance,
          lo_i - S_i A_j^N x0_j <= sum_k S_i A_j^(N-k-1) B_j u(k) <= hi_i - S_i A_j^N x0_j,
          the condensed dynamics of eq 2.7 on system j. Only the task's own plant has
          state variables (with sparse dynamics); the scenarios are always condensed.
Inverse: none needed (rows only).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pzc.lower.chain import Lowered, Reduction
from pzc.lower.passes.dynamics import actuator, input_columns


class ScenarioFinalBox(Reduction):
    name = "scenario-box"
    requires = ("indicators",)

    def apply(self, lowered: Lowered):
        task, ir = lowered.task, lowered.ir
        rows = [r for r in actuator(task).final if np.isfinite(r.tolerance)]
        if not task.scenarios or not rows:
            return lowered.with_(ir.mark_pass(self.name)), None
        U = input_columns(lowered, actuator(task).node)
        idx = [r.signal for r in rows]
        blocks, lo, hi = [], [], []
        for scenario in task.scenarios:
            phi, free = task.input_map(scenario), task.free_response(scenario)
            blocks.append(sp.csr_matrix(phi[idx]) @ U)
            lo.append(np.array([r.lo for r in rows]) - free[idx])
            hi.append(np.array([r.hi for r in rows]) - free[idx])
        ir, _ = ir.add_rows("scenario_final", sp.vstack(blocks, format="csr"), np.concatenate(lo),
                            np.concatenate(hi), self.name, (len(task.scenarios), len(rows)),
                            note="the final boxes on each worst-case system (eq 2.14)")
        return lowered.with_(ir.mark_pass(self.name)), None

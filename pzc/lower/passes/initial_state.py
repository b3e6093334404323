"""Pass ``initial-state``: the start values x(0) enter as constants.

Accepts: a dynamics pass's layout (Layout.dynamics, final_map; dynamics_rows if sparse).
Produces: condensed: f0 += S A^N x0 (the free response, eq 2.7 with x(0) != 0);
          sparse: the first dynamics rows x(1) - B u(0) = A x0 get A x0 as right side.
Inverse: none needed.
"""
from __future__ import annotations

import numpy as np
from dataclasses import replace

from pzc.lower.chain import Lowered, Reduction
from pzc.lower.passes.dynamics import actuator


class InitialState(Reduction):
    name = "initial-state"
    requires = ("dynamics", "final_map")

    def apply(self, lowered: Lowered):
        task, ir = lowered.task, lowered.ir
        load = actuator(task)
        F, f0 = lowered.layout.final_map
        if lowered.layout.dynamics == "condensed":
            return lowered.with_(ir.mark_pass(self.name), final_map=(F, f0 + task.free_response(load))), None
        rows = lowered.layout.dynamics_rows
        n = load.plant.order
        rhs = load.plant.A @ load.x0
        lo, hi = ir.row_lo.copy(), ir.row_hi.copy()
        lo[rows.start:rows.start + n] = rhs
        hi[rows.start:rows.start + n] = rhs
        return lowered.with_(replace(ir, row_lo=lo, row_hi=hi).mark_pass(self.name)), None

"""Pass ``mode-final-box``: every load's final lines on its condensed dynamics.

Accepts: circuit state c.
Produces: for each load j (actuator driven by node i_j) and final line r,
              lo_r - free_j[r] <= (Phi_j @ c[:, i_j])[r] <= hi_r - free_j[r]
          with Phi_j and free_j from ModeTask.input_maps / free_responses (eq 2.7:
          the signals at step N are the free response plus the input's contribution).
Inverse: none needed (rows only).
"""
from __future__ import annotations

from pzc.lower.rows import RowBuilder
from pzc.lower.chain import Lowered, Reduction


class ModeFinalBox(Reduction):
    name = "mode-final-box"
    requires = ("circuit_state",)

    def apply(self, lowered: Lowered):
        task, c = lowered.task, lowered.layout.circuit_state
        rb = RowBuilder()
        for load, phi, free in zip(task.loads, task.input_maps(), task.free_responses()):
            for row in load.final:
                terms = [(c.index(k, load.node), float(phi[row.signal, k]))
                         for k in range(task.steps)]
                rb.row(terms, row.lo - float(free[row.signal]), row.hi - float(free[row.signal]))
        ir = lowered.ir
        if rb.n:
            ir, _ = rb.add_to(ir, "final", self.name,
                              "each load's signals at step N inside their boxes")
        return lowered.with_(ir.mark_pass(self.name)), None

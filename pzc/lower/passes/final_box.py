"""Pass ``final-box``: every ``final`` line as two-sided rows on the signals at step N.

Accepts: Layout.final_map (F, f0) from the dynamics and initial-state passes.
Produces: target - tol - f0 <= F_i x <= target + tol - f0 for each final line i with a
          finite tolerance. A target-only line (tolerance inf, ``minimize error``) is no
          constraint and gets no row; the block "final" is always present (maybe empty).
Inverse: none needed (rows only).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pzc.lower.chain import Lowered, Reduction
from pzc.lower.passes.dynamics import actuator
from pzc.lower.rows import pad_columns


class FinalBox(Reduction):
    name = "final-box"
    requires = ("final_map",)

    def apply(self, lowered: Lowered):
        task, ir = lowered.task, lowered.ir
        F, f0 = lowered.layout.final_map
        F = pad_columns(F, ir.n_vars)
        boxes = [row for row in actuator(task).final if row.is_box]
        idx = [row.signal for row in boxes]
        lo = np.array([row.lo for row in boxes], dtype=float) - f0[idx]
        hi = np.array([row.hi for row in boxes], dtype=float) - f0[idx]
        ir, _ = ir.add_rows("final", sp.csr_matrix(F[idx]), lo, hi, self.name, (len(idx),),
                            note="signals at step N inside their tolerance boxes")
        return lowered.with_(ir.mark_pass(self.name)), None

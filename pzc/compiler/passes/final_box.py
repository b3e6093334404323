"""Pass ``final-box``: every ``final`` line as two-sided rows on the signals at step N.

Accepts: "final_map" (F, f0) from the dynamics and initial-state passes.
Produces: target - tol - f0 <= F_i x <= target + tol - f0 for each final line i.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pzc.compiler.passes.base import Lowered, pad_columns


class FinalBox:
    name = "final-box"

    def apply(self, lowered: Lowered) -> Lowered:
        task, ir = lowered.task, lowered.ir
        F, f0 = lowered.layout["final_map"]
        F = pad_columns(F, ir.n_vars)
        idx = [row.signal for row in task.final]
        lo = np.array([row.lo for row in task.final]) - f0[idx]
        hi = np.array([row.hi for row in task.final]) - f0[idx]
        ir, _ = ir.add_rows("final", sp.csr_matrix(F[idx]), lo, hi, self.name, (len(idx),),
                            note="signals at step N inside their tolerance boxes")
        return lowered.with_(ir.mark_pass(self.name))

"""Pass ``charge-limit``: at most K externally powered chargings (``limit charges K``).

Accepts: a transitions pass (Layout.edges, edge_block).
Produces: sum_k sum_j charges[j] e[k, j] <= K. With pairwise exclusion e is only a
          lower bound of the true indicator, so the row still bounds the true count.
Inverse: none needed (one row).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pzc.lower.chain import Lowered, Reduction
from pzc.lower.passes.objective import _edge_weights


class ChargeLimit(Reduction):
    name = "charge-limit"
    requires = ("edges", "edge_block")

    def apply(self, lowered: Lowered):
        K = lowered.task.charge_limit
        if K is None:
            return lowered, None
        row = sp.csr_matrix(_edge_weights(lowered, "charges").reshape(1, -1))
        ir, _ = lowered.ir.add_rows("charges", row, -np.inf, float(K), self.name, (1,),
                                    note=f"at most {K} chargings from the supply")
        return lowered.with_(ir.mark_pass(self.name)), None

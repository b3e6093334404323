"""Reformulation passes: small named steps that grow the IR from a DiscreteTask.

Each pass is an object with a ``name``, a docstring stating what it *Accepts*,
*Produces* and *Requires*, and ``apply(lowered) -> lowered`` returning a new
:class:`Lowered` (never changing its input). The chain is explicit and ordered
(``pzc.lower.levels.pass_chain``); ``Lowered.layout`` carries what later passes and
the decoder need (which IR block means what), so no pass reaches back into an earlier
stage.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
import scipy.sparse as sp

from pzc.task.plant import DiscreteTask
from pzc.ir import IRModel


@dataclass(frozen=True)
class Lowered:
    """The task, the IR built so far and the layout facts passes hand to each other.

    layout keys (set by the pass named in brackets):
      "levels"      Block of binaries z[k, l]                      [level-indicators]
      "edges"       list of (from, to, attrs) for the edge block    [transitions]
      "edge_block"  Block of transition indicators e[k, j]          [transitions/cost]
      "final_map"   (F, f0): signals at step N = F @ x + f0         [dynamics/initial]
      "states"      Block of x[k] for k = 1..N (sparse dynamics)    [dynamics]
    """

    task: DiscreteTask
    ir: IRModel
    layout: dict = field(default_factory=dict)

    def with_(self, ir: IRModel | None = None, **layout) -> "Lowered":
        new_layout = {**self.layout, **layout}
        return replace(self, ir=self.ir if ir is None else ir, layout=new_layout)


class Pass(Protocol):
    name: str

    def apply(self, lowered: Lowered) -> Lowered: ...


def selector(n_cols: int, rows: list[int], cols: list[int], vals: list[float] | np.ndarray) -> sp.csr_matrix:
    """A sparse matrix with ``vals`` at (rows, cols), sized (max row + 1, n_cols)."""
    rows = np.asarray(rows, dtype=np.int64)
    n_rows = int(rows.max()) + 1 if rows.size else 0
    return sp.csr_matrix((np.asarray(vals, float), (rows, np.asarray(cols, dtype=np.int64))),
                         shape=(n_rows, n_cols))


def pad_columns(M: sp.spmatrix, n_cols: int) -> sp.csr_matrix:
    """Widen a sparse matrix with zero columns (after later passes added variables)."""
    M = sp.csr_matrix(M)
    return sp.csr_matrix((M.data, M.indices, M.indptr), shape=(M.shape[0], n_cols))

"""Row-building helpers of the passes: vectorised sparse selectors for rows that form a
grid (one per step and level), and :class:`RowBuilder` for rows stated one at a time
(the circuit passes: N·M·n products, each with its own few terms)."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp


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


class RowBuilder:
    """An accumulator of sparse rows ``lo <= sum v·x[col] <= hi``, added to the IR in one call."""

    def __init__(self) -> None:
        self.r: list[int] = []
        self.c: list[int] = []
        self.v: list[float] = []
        self.lo: list[float] = []
        self.hi: list[float] = []

    @property
    def n(self) -> int:
        return len(self.lo)

    def row(self, terms, lo: float, hi: float) -> None:
        """Append lo <= sum(v * x[col] for col, v in terms) <= hi (zero terms dropped)."""
        i = len(self.lo)
        for col, val in terms:
            if val != 0.0:
                self.r.append(i)
                self.c.append(int(col))
                self.v.append(float(val))
        self.lo.append(float(lo))
        self.hi.append(float(hi))

    def matrix(self, n_cols: int) -> sp.csr_matrix:
        return sp.csr_matrix((np.array(self.v, float), (np.array(self.r, np.int64),
                                                         np.array(self.c, np.int64))),
                             shape=(self.n, n_cols))

    def add_to(self, ir, name: str, origin: str, note: str = "", shape: tuple | None = None):
        """Add the rows as block ``name`` (shape (n,) unless given)."""
        return ir.add_rows(name, self.matrix(ir.n_vars), np.array(self.lo), np.array(self.hi),
                           origin, shape or (self.n,), note)


def edge_weights(lowered, values) -> np.ndarray:
    """An objective (or row) vector over the edge indicators: ``values[j]`` on e[k, j]
    (or f[k, j]) at every step k, zero elsewhere. ``values``: per edge of Layout.edges,
    or a function of an edge's attributes."""
    ir, e, edges = lowered.ir, lowered.layout.edge_block, lowered.layout.edges
    w = np.array([float(values(d)) for _, _, d in edges]) if callable(values) else np.asarray(values, float)
    c = np.zeros(ir.n_vars)
    c[e.slice] = np.tile(w, lowered.task.steps)
    return c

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
    return triplets(rows, cols, vals, (n_rows, n_cols))


def triplets(rows, cols, vals, shape: tuple[int, int]) -> sp.csr_matrix:
    """``csr_matrix((vals, (rows, cols)), shape)``: the same canonical matrix (entries
    sorted by row and column, duplicates summed), built by one sort instead of scipy's
    COO conversion when no (row, col) repeats, which halves the cost of the small
    blocks every pass adds (docs/performance.md)."""
    r = np.asarray(rows, dtype=np.int64)
    c = np.asarray(cols, dtype=np.int64)
    v = np.asarray(vals, dtype=float)
    if shape[0] >= 2**31 or shape[1] >= 2**31 or r.size >= 2**31:
        return sp.csr_matrix((v, (r, c)), shape=shape)
    order = np.lexsort((c, r))
    r, c, v = r[order], c[order], v[order]
    if r.size > 1 and np.any((r[1:] == r[:-1]) & (c[1:] == c[:-1])):
        return sp.csr_matrix((v, (r, c)), shape=shape)  # duplicates: scipy sums them
    indptr = np.zeros(shape[0] + 1, np.int32)
    np.cumsum(np.bincount(r, minlength=shape[0]), out=indptr[1:])
    return sp.csr_matrix((v, c.astype(np.int32), indptr), shape=shape)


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
        return triplets(self.r, self.c, self.v, (self.n, n_cols))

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

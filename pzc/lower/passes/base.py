"""Row-building helpers of the fixed-level passes (vectorised sparse selectors).

The passes themselves are reductions (:mod:`pzc.lower.chain`): each has a ``name``, a
docstring stating what it *Accepts*, *Produces*, *Requires* and how it is inverted
(*Inverse*), ``accepts``, ``apply(lowered) -> (lowered, inverse data)`` and ``invert``.
The chain is explicit and ordered (``pzc.lower.levels.pass_chain``).
"""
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

"""Exact re-solves by enumeration and one nearest-neighbour query per sample.

The 2^m whitened input contributions M G u (see :mod:`.problem`) are built once and put
in a KD-tree; the integer optimum of eq 4.7 for an estimate x̂ is the nearest neighbour
of q = M (x_d - A^m x̂) (‖M v‖² = vᵀ W v). A Monte-Carlo batch of S estimates is one
vectorised query. The answer is exact up to floating-point rounding of the distances
(cKDTree with eps = 0 returns the true nearest neighbour); the returned error is
recomputed from the point, not taken from the tree.

Memory guard: at most m = 22 (2^22 ≈ 4.2 million points; ~70 MB of points for n = 2
plus the tree). Above it :class:`TableTooLarge` is raised; use
:func:`~pzc.analysis.sensing_solve.resolve` (meet in the middle) instead.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
from scipy.spatial import cKDTree

from .problem import ReSolveProblem, charge_limit_mask, decode, subset_points

MAX_TABLE_M = 22


class TableTooLarge(ValueError):
    """The enumeration table would have more than 2^MAX_TABLE_M points."""


def check_table_size(m: int, limit: int = MAX_TABLE_M) -> None:
    if m > limit:
        mb = (1 << m) * 8 * 4 / 2 ** 20
        raise TableTooLarge(
            f"an enumeration table for m = {m} remaining steps would hold 2^{m} = {1 << m:,} "
            f"sequences (~{mb:,.0f} MB for two states); the limit is m = {limit}. "
            f"Use resolve(), which switches to the exact meet-in-the-middle search above m = {limit}.")


def build_tree(points: np.ndarray) -> cKDTree:
    # unbalanced, non-compact: 2-3x faster to build, queries as fast (measured)
    return cKDTree(points, balanced_tree=False, compact_nodes=False)


class ErrorTable:
    """All allowed sequences of one re-solve problem, for batched exact queries.

    `mask` (optional, bool of length 2^m, bit j of the index = u_j) restricts the
    allowed sequences, e.g. :func:`~.problem.charge_limit_mask`.
    """

    def __init__(self, A, B, u_on, W, m: int, x_d, mask: Optional[np.ndarray] = None):
        check_table_size(int(m))
        self.problem = ReSolveProblem.create(A, B, u_on, W, m, x_d)
        points = subset_points(self.problem.columns())
        if mask is None:
            self.codes = None
        else:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (1 << self.problem.m,):
                raise ValueError(f"the mask must have 2^m = {1 << self.problem.m} entries, got {mask.shape}")
            if not mask.any():
                raise ValueError("the mask allows no input sequence")
            self.codes = np.flatnonzero(mask)
            points = points[self.codes]
        self.points = points
        self.tree = build_tree(points)

    @property
    def m(self) -> int:
        return self.problem.m

    @property
    def size(self) -> int:
        return len(self.points)

    def solve_codes(self, xhat, workers: int = 1):
        """Optimal codes (S,) int64 and errors (S,) for a batch of estimates."""
        q = self.problem.queries(xhat)
        _, row = self.tree.query(q, k=1, workers=workers)
        diff = self.points[row] - q
        errors = np.einsum("ij,ij->i", diff, diff)
        codes = row if self.codes is None else self.codes[row]
        return np.asarray(codes, dtype=np.int64), errors

    def solve_batch(self, xhat, workers: int = 1):
        """Best sequences (S, m) uint8 (u(T_u .. N-1)) and their errors (S,)."""
        codes, errors = self.solve_codes(xhat, workers)
        return decode(codes, self.m), errors


class ChargeLimitedTable:
    """At most `max_rises` off -> on edges (external charges) in u(T_u .. N-1), counting
    the edge from u(T_u - 1) = prev: one :class:`ErrorTable` per previous input."""

    def __init__(self, A, B, u_on, W, m: int, x_d, max_rises: int):
        self.max_rises = int(max_rises)
        self.tables = {prev: ErrorTable(A, B, u_on, W, m, x_d,
                                        mask=charge_limit_mask(int(m), self.max_rises, prev))
                       for prev in (0, 1)}
        self.problem = self.tables[0].problem

    @property
    def m(self) -> int:
        return self.problem.m

    def solve_batch(self, xhat, prev, workers: int = 1):
        """`prev`: u(T_u - 1) per sample (S,) or one value for all."""
        xhat = self.problem.batch(xhat)
        prev = np.broadcast_to(np.asarray(prev, dtype=np.int64), (len(xhat),))
        if not np.isin(prev, (0, 1)).all():
            raise ValueError("the previous input must be 0 or 1")
        seqs = np.zeros((len(xhat), self.m), dtype=np.uint8)
        errors = np.zeros(len(xhat))
        for value, table in self.tables.items():
            rows = np.flatnonzero(prev == value)
            if rows.size:
                seqs[rows], errors[rows] = table.solve_batch(xhat[rows], workers)
        return seqs, errors

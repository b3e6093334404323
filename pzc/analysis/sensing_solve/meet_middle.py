"""Exact re-solves for longer remaining horizons: meet in the middle.

Split u(T_u .. N-1) into a left part (the first m1 inputs) and a right part (the last
m2 = m - m1). The final error of eq 4.7 is ‖p1 + p2 - q‖² with p1 = M G1 u1 and
p2 = M G2 u2 (whitened, :mod:`.problem`), so for each of the 2^m1 left parts the best
right part is the nearest neighbour of q - p1 among the 2^m2 right points: one KD-tree
(built once, shared by every sample) and 2^m1 queries per sample give the exact optimum
over all 2^m sequences. Cost: ~2^m2 · 0.4 µs to build, ~2^m1 · 2.5 µs per sample
(measured on two states, see docs/performance.md); the split minimises that for the
expected number of samples (`samples_hint`), with at most 2^22 right points.

A charge limit (at most K off -> on edges, the first counted from u(T_u - 1)) splits
exactly too: a left part with r1 edges ending in u_{m1-1} = b may be followed by any
right part with at most K - r1 edges given b, so there is one tree per (b, budget).
"""
from __future__ import annotations

from typing import Optional

import numpy as np
from .enumerate_kd import build_tree
from .problem import ReSolveProblem, decode, rises, subset_points

MAX_MITM_M = 40
MAX_POINTS_BITS = 22       # all right trees together hold at most 2^22 points (as the table)
BUILD_S_PER_POINT = 0.4e-6  # measured: cKDTree build per point, two states
QUERY_S = 2.5e-6            # measured: one nearest-neighbour query into ~2^20 points
QUERY_CHUNK = 1 << 20      # query points per vectorised call (memory ~ 16 MB per state)


class HorizonTooLong(ValueError):
    """Even the meet-in-the-middle search would take too long."""


class _RightTrees:
    """KD-trees over the right parts allowed by (boundary input b, edge budget k)."""

    def __init__(self, cols: np.ndarray, max_rises: Optional[int]):
        self.points = subset_points(cols)
        self.bits = len(cols)
        self.cap = None
        if max_rises is None:
            self.trees = {None: (None, build_tree(self.points))}
            return
        cap = min(int(max_rises), (self.bits + 1) // 2)   # more edges than that cannot occur
        self.cap = cap
        self.trees = {}
        for b in (0, 1):
            r = rises(self.bits, b)
            for k in range(cap + 1):
                codes = np.flatnonzero(r <= k)
                self.trees[(b, k)] = (codes, build_tree(self.points[codes]))

    def key(self, b: int, budget: int):
        return None if self.cap is None else (b, min(budget, self.cap))

    def query(self, key, targets: np.ndarray, workers: int):
        codes, tree = self.trees[key]
        dist, row = tree.query(targets, k=1, workers=workers)
        return dist, (row if codes is None else codes[row])


class MeetInTheMiddle:
    """Exact batched re-solves for m up to MAX_MITM_M, optionally charge limited."""

    def __init__(self, A, B, u_on, W, m: int, x_d, max_rises: Optional[int] = None,
                 right_bits: Optional[int] = None, samples_hint: int = 1000):
        if int(m) > MAX_MITM_M:
            raise HorizonTooLong(
                f"m = {m} remaining steps: the exact meet-in-the-middle search is limited to "
                f"m = {MAX_MITM_M} (2^{MAX_MITM_M - MAX_POINTS_BITS} nearest-neighbour queries per "
                f"sample there); update later or shorten the horizon")
        self.problem = ReSolveProblem.create(A, B, u_on, W, m, x_d)
        self.max_rises = None if max_rises is None else int(max_rises)
        self.m2 = self._right_bits(right_bits, samples_hint)
        self.m1 = self.problem.m - self.m2
        cols = self.problem.columns()
        self.left = subset_points(cols[: self.m1])
        self.right = _RightTrees(cols[self.m1:], self.max_rises)
        self.groups = {prev: self._left_groups(prev) for prev in (0, 1)}

    def _right_bits(self, right_bits: Optional[int], samples: int) -> int:
        """The split: given, or the m2 of least estimated time to build the right trees
        once and answer `samples` samples (2^m1 queries each), under the memory cap."""
        m = self.problem.m
        if right_bits is not None:
            return max(0, min(m, int(right_bits)))
        trees = 1 if self.max_rises is None else 2 * (self.max_rises + 1)
        cap = max(0, min(m, MAX_POINTS_BITS - int(np.ceil(np.log2(trees)))))

        def cost(m2):
            return trees * 2.0 ** m2 * BUILD_S_PER_POINT + max(1, samples) * 2.0 ** (m - m2) * QUERY_S

        return min(range(cap + 1), key=cost)

    def _left_groups(self, prev: int) -> list:
        """[(tree key, left codes)]: the left parts that share one right tree."""
        if self.max_rises is None:
            return [(None, np.arange(len(self.left)))]
        r1 = rises(self.m1, prev)
        last = (np.arange(len(self.left)) >> (self.m1 - 1)) & 1 if self.m1 else np.full(1, prev)
        budget = np.minimum(self.max_rises - r1.astype(np.int64), self.right.cap)
        groups = []
        for b in (0, 1):
            for k in range(self.right.cap + 1):
                codes = np.flatnonzero((last == b) & (budget == k))   # budget < 0: too many edges
                if codes.size:
                    groups.append((self.right.key(b, k), codes))
        return groups

    @property
    def m(self) -> int:
        return self.problem.m

    def solve_batch(self, xhat, prev=0, workers: int = 1):
        """Best sequences (S, m) uint8 and errors (S,); `prev` = u(T_u - 1) matters only
        with a charge limit (one value or one per sample)."""
        xhat = self.problem.batch(xhat)
        q = self.problem.queries(xhat)
        prev = np.broadcast_to(np.asarray(prev, dtype=np.int64), (len(q),))
        if not np.isin(prev, (0, 1)).all():
            raise ValueError("the previous input must be 0 or 1")
        left_codes = np.zeros(len(q), dtype=np.int64)
        right_codes = np.zeros(len(q), dtype=np.int64)
        for value in (0, 1):
            rows = np.flatnonzero(prev == value)
            step = max(1, QUERY_CHUNK // max(1, len(self.left)))
            for start in range(0, rows.size, step):
                chunk = rows[start: start + step]
                left_codes[chunk], right_codes[chunk] = self._solve_chunk(q[chunk], value, workers)
        diff = self.left[left_codes] + self.right.points[right_codes] - q
        errors = np.einsum("ij,ij->i", diff, diff)
        seqs = np.concatenate([decode(left_codes, self.m1), decode(right_codes, self.m2)], axis=1)
        return seqs, errors

    def _solve_chunk(self, q: np.ndarray, prev: int, workers: int):
        """For each sample the best (left, right) pair over every left group."""
        best = np.full(len(q), np.inf)
        best_left = np.zeros(len(q), dtype=np.int64)
        best_right = np.zeros(len(q), dtype=np.int64)
        for key, codes in self.groups[prev]:
            targets = q[:, None, :] - self.left[codes][None, :, :]     # (S, L, r)
            dist, right = self.right.query(key, targets.reshape(-1, q.shape[1]), workers)
            dist, right = dist.reshape(len(q), -1), right.reshape(len(q), -1)
            col = np.argmin(dist, axis=1)
            d = dist[np.arange(len(q)), col]
            better = d < best
            best[better] = d[better]
            best_left[better] = codes[col[better]]
            best_right[better] = right[better, col[better]]
        return best_left, best_right

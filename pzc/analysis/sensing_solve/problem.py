"""The re-solve problem at an update time, shared by the exact solvers of this package.

At update time T_u the estimate x̂(T_u) is known and the remaining m = N - T_u binary
inputs u(T_u .. N-1) are chosen to minimise the weighted final error (thesis eqs 4.7,
4.17 with a weight W, section 4.4)

    e(u) = (x̂_N - x_d)ᵀ W (x̂_N - x_d),   x̂_N = A^m x̂ + Σ_j g_j u_j,
    g_j = A^{m-1-j} B u_on  (u_j = u(T_u + j), j = 0 .. m-1).

With W = Mᵀ M (M from the eigen-decomposition, so a positive semidefinite W of rank r
gives r rows), e(u) = ‖M G u - q‖², q = M (x_d - A^m x̂): the integer optimum is the
nearest neighbour of q among the 2^m points M G u. Everything here only depends on
(A, B, u_on, W, m, x_d), never on x̂, so it is computed once and reused for a batch.

Sequences are encoded as integers: bit j of the index is u_j (u(T_u + j)).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _as_matrix(A) -> np.ndarray:
    A = np.atleast_2d(np.asarray(A, dtype=float))
    if A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be square, got shape {A.shape}")
    return A


def weight_root(W, n: int) -> np.ndarray:
    """M with Mᵀ M = W, one row per positive eigenvalue of W (why: a semidefinite W,
    e.g. weighting only the angle, gives a lower-dimensional nearest-neighbour search)."""
    W = np.asarray(W, dtype=float)
    if W.ndim == 1:
        W = np.diag(W)
    if W.shape != (n, n):
        raise ValueError(f"W must be ({n}, {n}) or a diagonal of length {n}, got shape {W.shape}")
    if not np.allclose(W, W.T, rtol=1e-12, atol=0.0):
        raise ValueError("W must be symmetric")
    lam, V = np.linalg.eigh(W)
    scale = max(float(np.max(np.abs(lam))), 1e-300)
    if lam.min() < -1e-12 * scale:
        raise ValueError(f"W must be positive semidefinite (smallest eigenvalue {lam.min():.3g})")
    keep = lam > 1e-14 * scale
    if not keep.any():
        raise ValueError("W is zero: every input sequence has the same error")
    return np.sqrt(lam[keep])[:, None] * V[:, keep].T


@dataclass(frozen=True)
class ReSolveProblem:
    """(A, B, u_on, W, m, x_d) of eq 4.7 with the precomputed linear maps."""

    A: np.ndarray
    B: np.ndarray
    u_on: float
    W: np.ndarray
    m: int
    x_d: np.ndarray
    M: np.ndarray = field(init=False, repr=False)      # (r, n): Mᵀ M = W
    Am: np.ndarray = field(init=False, repr=False)     # (n, n): A^m
    G: np.ndarray = field(init=False, repr=False)      # (n, m): g_j = A^{m-1-j} B u_on

    @classmethod
    def create(cls, A, B, u_on, W, m: int, x_d) -> "ReSolveProblem":
        A = _as_matrix(A)
        n = A.shape[0]
        B = np.asarray(B, dtype=float).reshape(n)
        x_d = np.asarray(x_d, dtype=float).reshape(n)
        if int(m) != m or m < 0:
            raise ValueError(f"the remaining horizon m must be a non-negative integer, got {m}")
        W = np.asarray(W, dtype=float)
        return cls(A, B, float(u_on), np.diag(W) if W.ndim == 1 else W, int(m), x_d)

    def __post_init__(self):
        n = self.A.shape[0]
        object.__setattr__(self, "M", weight_root(self.W, n))
        cols, g = [], self.B * self.u_on
        for _ in range(self.m):             # g_{m-1} = B u_on, g_{m-2} = A B u_on, ...
            cols.append(g)
            g = self.A @ g
        G = np.array(cols[::-1]).T.reshape(n, self.m)
        object.__setattr__(self, "G", G)
        object.__setattr__(self, "Am", np.linalg.matrix_power(self.A, self.m))

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def columns(self) -> np.ndarray:
        """The whitened input contributions M g_j, shape (m, r)."""
        return (self.M @ self.G).T

    def queries(self, xhat) -> np.ndarray:
        """q = M (x_d - A^m x̂) for a batch x̂ (S, n), shape (S, r) (eq 4.7)."""
        xhat = self.batch(xhat)
        return (self.x_d - xhat @ self.Am.T) @ self.M.T

    def batch(self, xhat) -> np.ndarray:
        xhat = np.asarray(xhat, dtype=float)
        if xhat.ndim == 1:
            xhat = xhat[None, :]
        if xhat.ndim != 2 or xhat.shape[1] != self.n:
            raise ValueError(f"x̂ must have shape (S, {self.n}), got {xhat.shape}")
        return xhat

    def errors(self, xhat, sequences) -> np.ndarray:
        """e(u) evaluated directly in state coordinates (the independent check)."""
        xhat = self.batch(xhat)
        u = np.asarray(sequences, dtype=float).reshape(len(xhat), self.m)
        d = xhat @ self.Am.T + u @ self.G.T - self.x_d
        return np.einsum("si,ij,sj->s", d, self.W, d)


def subset_points(cols: np.ndarray) -> np.ndarray:
    """Σ_j c_j u_j for every index (bit j = u_j), by doubling: O(2^k r), no bit matrix."""
    k, r = cols.shape
    P = np.empty((1 << k, r))
    P[0] = 0.0
    for j in range(k):
        P[1 << j: 2 << j] = P[: 1 << j] + cols[j]
    return P


def decode(index, bits: int) -> np.ndarray:
    """Sequences (S, bits) uint8 from integer codes (bit j = u_j)."""
    index = np.asarray(index, dtype=np.int64)
    return ((index[:, None] >> np.arange(bits, dtype=np.int64)) & 1).astype(np.uint8)


def rises(bits: int, prev: int) -> np.ndarray:
    """Rising edges (off -> on: one external charge each) of every code of `bits` inputs,
    given the input u(T_u - 1) = prev before the first one."""
    idx = np.arange(1 << bits, dtype=np.int64)
    before = (idx << 1) | int(prev)                      # bit j = u_{j-1}
    return np.bitwise_count(idx & ~before & ((1 << bits) - 1)).astype(np.int16)


def charge_limit_mask(m: int, max_rises: int, prev: int) -> np.ndarray:
    """Allowed codes: at most `max_rises` off -> on edges given u(T_u - 1) = prev."""
    if prev not in (0, 1):
        raise ValueError(f"the previous input must be 0 or 1, got {prev}")
    return rises(m, prev) <= int(max_rises)

"""The convex quadratic of the outer approximation as a sum of squared residuals.

``minimize error`` has f(x) = sum_i w_i (s_i - t_i)² with s = F x + f0 (eq 2.9 with
weights, eq 4.17): Q = 2 F_wᵀ W F_w has rank r <= the number of weighted final lines.
Written over x, a tangent of f at x_k is f(x_k) + ∇f(x_k)·(x - x_k): its terms are of
the size of the free-response error while f near the optimum is ~1e-8 of it (examples/
sensing.pzs `single`), so the cut rows cancel to ~eps·|f(0)| and HiGHS's absolute
tolerances swamp what is left. Factored instead,

    f(x) = f* + c_perp·x + sum_j kappa_j rho_j²,
    rho_j = (u_j·x + a_j) / d_j,   kappa_j = ½ lambda_j d_j²,

with (lambda_j, u_j) the eigenpairs of Q above ``EIG_REL`` of its largest, a_j =
u_j·c / lambda_j (c's part in Q's range), c_perp the rest of c (0 for an error
objective, whose c lies in Q's range) and f* = c0 - sum_j ½ lambda_j a_j² the constant
(0 up to rounding for an error objective with independent final lines). rho_j is a
(rotated, weighted) final residual divided by d_j, a power of two at least its
largest magnitude over the columns' bounds, so |rho_j| <= 1: the tangent of rho² at
r̂ is 2 r̂ rho - r̂², a row of two well-scaled coefficients whatever the optimum's size.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: eigenvalues below this fraction of the largest are rounding noise of a rank-r Q
EIG_REL = 1e-12


@dataclass(frozen=True)
class Residuals:
    support: np.ndarray  # the columns Q touches
    U: np.ndarray  # (r, |support|): u_j over the support
    a: np.ndarray  # (r,)
    d: np.ndarray  # (r,) powers of two, rho_j = (u_j·x + a_j) / d_j
    kappa: np.ndarray  # (r,) ½ lambda_j d_j²
    c_perp: np.ndarray  # (n,) the linear part outside Q's range
    f_star: float
    scale: float  # |f(0)| + sum ½ lambda_j a_j²: the size of the terms that cancel
    dropped: float  # bound on the rounding-noise part of c_perp left out (|.|·|x|)

    @property
    def rank(self) -> int:
        return int(self.a.size)

    def rho(self, x: np.ndarray) -> np.ndarray:
        return (self.U @ x[self.support] + self.a) / self.d

    def value(self, x: np.ndarray) -> float:
        """f(x) from the factors (the exact evaluation is the caller's)."""
        r = self.rho(x)
        return self.f_star + float(self.c_perp @ x) + float(self.kappa @ (r * r))


def factor(Q, c: np.ndarray, c0: float, lb: np.ndarray, ub: np.ndarray) -> Residuals:
    """Residuals of f = c0 + c·x + ½xᵀQx (Q symmetric positive semidefinite, sparse)."""
    n = c.size
    support = np.unique(Q.nonzero()[0]) if Q.nnz else np.zeros(0, dtype=int)
    if support.size:
        lam, vec = np.linalg.eigh(Q[support][:, support].toarray())
        keep = lam > EIG_REL * max(float(lam.max()), 0.0)
        lam, U = lam[keep], vec[:, keep].T
    else:
        lam, U = np.zeros(0), np.zeros((0, 0))
    cs = c[support]
    a = (U @ cs) / lam if lam.size else np.zeros(0)
    c_perp = c.copy()
    if lam.size:
        c_perp[support] = cs - U.T @ (U @ cs)
    magnitude = np.where(np.isfinite(lb) & np.isfinite(ub),
                         np.maximum(np.abs(lb), np.abs(ub)), 1.0)
    reach = np.abs(a) + np.abs(U) @ magnitude[support] if lam.size else np.zeros(0)
    d = np.exp2(np.ceil(np.log2(np.maximum(reach, 1e-300))))
    noise = np.abs(c_perp) <= EIG_REL * float(np.abs(c).max(initial=0.0))
    dropped = float(np.abs(c_perp[noise]) @ magnitude[noise]) if n else 0.0
    c_perp[noise] = 0.0
    half = 0.5 * lam * a * a
    return Residuals(support=support, U=U, a=a, d=d, kappa=0.5 * lam * d * d, c_perp=c_perp,
                     f_star=float(c0 - half.sum()), scale=float(abs(c0) + half.sum()),
                     dropped=dropped)

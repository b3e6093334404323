"""The stochastic plant of thesis chapter IV (eq 4.1), as plain numpy data.

    x(k+1) = A x(k) + B u(k) + Bw w(k),   w(k) ~ N(0, Q)
    y(k)   = C x(k) + v(k),                v(k) ~ N(0, R)
    x(0)   ~ N(x0, P0)

u(k) is in volts (an on-off input takes the values 0 and ``u_on``). The objective of
the chapter is the expected weighted final error E[(x(N) - x_d)' W (x(N) - x_d)]
(eq 4.2 with W = I; section 4.4 weights the angle, see :mod:`.cases`).

Nothing here imports the pzc language layers: the sensing mathematics is a library the
language and the integer re-solver build on.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


def _matrix(value, shape: tuple[int, int], name: str) -> np.ndarray:
    arr = np.array(value, dtype=float, ndmin=2)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def _vector(value, n: int, name: str) -> np.ndarray:
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False)
class StochasticPlant:
    """Discrete LTI plant with process noise, measurement noise and a random start.

    ``Bw`` defaults to ``B`` as a column: the disturbance is a voltage added to the input
    (thesis 4.4: "disturbances ... with standard deviation sqrt(10) V"), so ``Q`` is
    in V^2. ``W`` defaults to the identity (eq 4.2 unweighted). ``x0`` is the mean of
    the initial state and the filter's initial estimate; it defaults to zero (4.1).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P0: np.ndarray
    N: int
    x_d: np.ndarray
    W: np.ndarray | None = None
    Bw: np.ndarray | None = None
    u_on: float = 20.0
    x0: np.ndarray | None = None
    name: str = field(default="plant")

    def __post_init__(self):
        A = np.array(self.A, dtype=float, ndmin=2)
        n = A.shape[0]
        _matrix(A, (n, n), "A")
        B = _vector(self.B, n, "B")
        C = np.array(self.C, dtype=float, ndmin=2)
        p = C.shape[0]
        _matrix(C, (p, n), "C")
        Bw = B[:, None] if self.Bw is None else np.array(self.Bw, dtype=float, ndmin=2)
        if Bw.shape[0] != n and Bw.shape[1] == n:
            Bw = Bw.T  # a single disturbance column given as a row
        k = Bw.shape[1]
        _matrix(Bw, (n, k), "Bw")
        W = np.eye(n) if self.W is None else self.W
        x0 = np.zeros(n) if self.x0 is None else self.x0
        if int(self.N) != self.N or self.N < 1:
            raise ValueError(f"N must be a positive integer, got {self.N}")
        values = dict(A=A, B=B, C=C, Bw=Bw,
                      Q=_matrix(self.Q, (k, k), "Q"), R=_matrix(self.R, (p, p), "R"),
                      P0=_matrix(self.P0, (n, n), "P0"), W=_matrix(W, (n, n), "W"),
                      x_d=_vector(self.x_d, n, "x_d"), x0=_vector(x0, n, "x0"),
                      N=int(self.N), u_on=float(self.u_on))
        for key, val in values.items():
            if isinstance(val, np.ndarray):
                val.setflags(write=False)
            object.__setattr__(self, key, val)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def p(self) -> int:
        return self.C.shape[0]

    @property
    def G(self) -> np.ndarray:
        """Per-step process-noise covariance of the state, Bw Q Bw'."""
        return self.Bw @ self.Q @ self.Bw.T

    def with_(self, **changes) -> "StochasticPlant":
        """A copy with some fields replaced (the dataclass is frozen)."""
        return replace(self, **changes)

    def full_measurement(self) -> "StochasticPlant":
        """The section 4.4.1 variant: every state measured (C = I), no noise (R = 0)."""
        return self.with_(C=np.eye(self.n), R=np.zeros((self.n, self.n)),
                          name=self.name + " (C=I, R=0)")

"""Sampling a linear model: zero-order hold (thesis eq 2.2) and its inverse, on plain
matrices (the semantic stage uses the inverse to refuse a resampling without a real
continuous equivalent; the task stage uses both to discretise actuators)."""
from __future__ import annotations

import numpy as np


def zoh(Ac: np.ndarray, Bc: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq 2.3: exact discretisation for inputs held constant over each sample, as the
    exponential of the block matrix: expm(Ts [[Ac, Bc], [0, 0]]) = [[Ad, Bd], [0, 1]].

    The same product Ts * M handed to the same ``scipy.linalg.expm`` as
    ``scipy.signal.cont2discrete(..., method="zoh")``, so the numbers are the same to the
    last bit, without importing scipy.signal (a large share of pzc's start-up)."""
    import scipy.linalg

    n, Bc = Ac.shape[0], np.asarray(Bc)
    m = 1 if Bc.ndim == 1 else Bc.shape[1]  # one input (a vector Bc) or m columns
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = Ac, Bc.reshape(n, m)
    E = scipy.linalg.expm(Ts * M)
    return E[:n, :n], (E[:n, n] if Bc.ndim == 1 else E[:n, n:])


def held_input_path(Ac, Bc, inputs, Ts: float, per_step: int, x0=None, starts=None) -> np.ndarray:
    """The states at ``per_step`` points per sample and at the end ((N per_step + 1, n)):
    the continuous model with each step's input held (eq 2.2, through :func:`zoh` of one
    sub-interval), from ``x0``, or restarted at each sample from ``starts[k]`` (a
    recorded state, so that a jump at a sample, e.g. process noise, stays visible)."""
    Ad, Bd = zoh(np.asarray(Ac, float), np.asarray(Bc, float), Ts / per_step)
    x = np.asarray(x0 if starts is None else starts[0], dtype=float)
    path = []
    for k, u in enumerate(inputs):
        if starts is not None:
            x = np.asarray(starts[k], dtype=float)
        for _ in range(per_step):
            path.append(x)
            x = Ad @ x + Bd @ np.atleast_1d(u) if Bd.ndim == 2 else Ad @ x + Bd * u
    path.append(x)
    return np.asarray(path)


def matrix_log(M: np.ndarray) -> np.ndarray:
    """log(M) by eigendecomposition when M is well diagonalisable (the usual case, and
    ~100x faster than scipy.linalg.logm's inverse scaling and squaring), else logm."""
    w, V = np.linalg.eig(M)
    if np.all(np.abs(w) > 0) and np.linalg.cond(V) < 1e6:
        V_inv = np.linalg.inv(V)
        if np.allclose(V @ np.diag(w) @ V_inv, M, rtol=1e-10, atol=1e-12 * np.abs(M).max()):
            L = V @ np.diag(np.log(w.astype(complex))) @ V_inv
            return L if np.max(np.abs(L.imag)) > 1e-9 * max(1.0, np.max(np.abs(L.real))) else L.real
    import scipy.linalg

    return scipy.linalg.logm(M)


def discrete_to_continuous(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse ZOH: logm of [[A, B], [0, 1]] / Ts = [[Ac, Bc], [0, 0]]."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n], M[n, n] = A, B, 1.0
    L = matrix_log(M)
    if np.iscomplexobj(L):
        if np.max(np.abs(L.imag)) > 1e-9 * max(1.0, np.max(np.abs(L.real))):
            raise ValueError("the discrete model has no real continuous equivalent "
                             "(a negative real eigenvalue); it cannot be resampled")
        L = L.real
    L /= Ts
    return L[:n, :n], L[:n, n]

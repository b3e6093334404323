"""Actuator models -> sampled linear plants (thesis eqs 2.1-2.4).

Continuous models are discretised with a zero-order hold (``scipy.signal.cont2discrete``),
which is exact for the piecewise-constant voltages a switching circuit applies. A
discrete actuator sampled at another rate than the task's is resampled through its
continuous equivalent (matrix logarithm of the ZOH block matrix).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.signal

from pzc.semantic import model
from pzc.task.plant import DiscretePlant
from pzc.semantic.signals import signal_infos


def continuous_physical(act: model.PhysicalActuator) -> tuple[np.ndarray, np.ndarray]:
    """Eq 2.2: x = [theta, omega], Ac = [[0, 1], [-k/J, -b/J]], Bc = [0, G/J]."""
    J, b, k, G = act.inertia, act.damping, act.stiffness, act.gain
    Ac = np.array([[0.0, 1.0], [-k / J, -b / J]])
    Bc = np.array([0.0, G / J])
    return Ac, Bc


def continuous_transfer(act: model.TransferActuator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A state-space realisation of num/den whose signals are y and its derivatives.

    Start from the controllable canonical form (scipy.signal.tf2ss), then change
    coordinates to x' = S x with S rows C Ac^i (i < relative degree r). When the
    numerator is constant, r = n and S is invertible, so the state *is* [y, y', ...];
    otherwise the state stays canonical and S picks the named signals.
    """
    Ac, Bc, Cc, Dc = scipy.signal.tf2ss(np.asarray(act.num, float), np.asarray(act.den, float))
    n = Ac.shape[0]
    r = len(act.den) - 1 - (len(np.trim_zeros(np.asarray(act.num, float), "f")) - 1)
    rows, row = [], Cc[0]
    for _ in range(r):
        rows.append(row)
        row = row @ Ac
    S = np.array(rows)
    if r == n:
        T_inv = np.linalg.inv(S)
        return S @ Ac @ T_inv, S @ Bc[:, 0], np.eye(n)
    return Ac, Bc[:, 0], S


def zoh(Ac: np.ndarray, Bc: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq 2.3: exact discretisation for inputs held constant over each sample."""
    n = Ac.shape[0]
    Ad, Bd, *_ = scipy.signal.cont2discrete(
        (Ac, Bc.reshape(n, 1), np.eye(n), np.zeros((n, 1))), Ts, method="zoh"
    )
    return np.asarray(Ad), np.asarray(Bd)[:, 0]


def matrix_log(M: np.ndarray) -> np.ndarray:
    """log(M) by eigendecomposition when M is well diagonalisable (the usual case, and
    ~100x faster than scipy.linalg.logm's inverse scaling and squaring), else logm."""
    w, V = np.linalg.eig(M)
    if np.all(np.abs(w) > 0) and np.linalg.cond(V) < 1e6:
        V_inv = np.linalg.inv(V)
        if np.allclose(V @ np.diag(w) @ V_inv, M, rtol=1e-10, atol=1e-12 * np.abs(M).max()):
            L = V @ np.diag(np.log(w.astype(complex))) @ V_inv
            return L if np.max(np.abs(L.imag)) > 1e-9 * max(1.0, np.max(np.abs(L.real))) else L.real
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


def plant_for(act: model.Actuator, Ts: float) -> DiscretePlant:
    """The sampled plant of an actuator at sample time ``Ts`` (seconds)."""
    infos = signal_infos(act)
    names = tuple(s.name for s in infos)
    units = tuple(s.unit for s in infos)
    if isinstance(act, model.PhysicalActuator):
        Ac, Bc = continuous_physical(act)
        A, B = zoh(Ac, Bc, Ts)
        return DiscretePlant(A, B, Ts, np.eye(2), names, units, Ac, Bc,
                             note=f"ZOH of eq 2.1 at {Ts:g} s")
    if isinstance(act, model.TransferActuator):
        Ac, Bc, S = continuous_transfer(act)
        A, B = zoh(Ac, Bc, Ts)
        return DiscretePlant(A, B, Ts, S, names, units, Ac, Bc,
                             note=f"ZOH of the transfer function at {Ts:g} s")
    A0, B0 = np.array(act.A, float), np.array(act.B, float)
    n = A0.shape[0]
    if np.isclose(Ts, act.sample, rtol=1e-9, atol=0.0):
        return DiscretePlant(A0, B0, act.sample, np.eye(n), names, units,
                             note=f"given matrices at {act.sample:g} s")
    Ac, Bc = discrete_to_continuous(A0, B0, act.sample)
    A, B = zoh(Ac, Bc, Ts)
    return DiscretePlant(A, B, Ts, np.eye(n), names, units, Ac, Bc,
                         note=f"resampled from {act.sample:g} s to {Ts:g} s via logm")

"""Actuator models -> sampled linear plants (thesis eqs 2.1-2.4).

Continuous models are discretised with a zero-order hold (:func:`pzc.physics.sampling.zoh`),
which is exact for the piecewise-constant voltages a switching circuit applies. A
discrete actuator sampled at another rate than the task's is resampled through its
continuous equivalent (matrix logarithm of the ZOH block matrix).
"""
from __future__ import annotations

import numpy as np

from pzc.semantic import model
from pzc.physics.sampling import discrete_to_continuous, zoh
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

    Start from the controllable canonical form (:func:`controllable_canonical`), then
    change coordinates to x' = S x with S rows C Ac^i (i < relative degree r). When the
    numerator is constant, r = n and S is invertible, so the state *is* [y, y', ...];
    otherwise the state stays canonical and S picks the named signals.
    """
    Ac, Bc, Cc = controllable_canonical(np.asarray(act.num, float), np.asarray(act.den, float))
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


def controllable_canonical(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Ac, Bc as a column, Cc as a row) of a strictly proper num/den (the semantic stage
    refuses any other), highest power first: Ac's first row is -den[1:] / den[0] with
    ones below the diagonal, Bc = e1, Cc the numerator over den[0] padded to n. The
    realisation scipy.signal.tf2ss returns, with the same arithmetic (a test compares
    them), written out so that discretising does not import scipy.signal, a large share
    of pzc's start-up (docs/performance.md)."""
    num, den = num / den[0], den / den[0]
    n = len(den) - 1
    Ac = np.vstack([-den[1:], np.eye(n - 1, n)])
    Cc = np.concatenate([np.zeros(n - len(num)), num])[np.newaxis, :]
    return Ac, np.eye(n, 1), Cc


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

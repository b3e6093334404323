"""Intermittent Kalman filter: covariances (eqs 4.6, 4.20, 4.21), gains, estimates (4.3-4.5).

Between measurements the filter only predicts; at a measurement time T it corrects.
Covariance recursion over a schedule T_1 < T_2 < ... < T_a (all in 0..N-1)::

    P_{T_1}        = A^{T_1} P0 A'^{T_1} + sum_{i<T_1} A^i G A'^i             (eq 4.6)
    K_j            = P_{T_j} C' [C P_{T_j} C' + R]^-1                         (gain, eq 4.4)
    P_{T_j/T_j}    = P_{T_j} - K_j C P_{T_j}                                  (eq 4.20)
    P_{T_{j+1}}    = A^d P_{T_j/T_j} A'^d + sum_{i<d} A^i G A'^i,  d = T_{j+1} - T_j  (eq 4.21)

with G = Bw Q Bw'. The thesis prints B Q B' in 4.6 and 4.21 (the same thing for its
Bw = B) and, in 4.21, the prior P_{T_{a-1}} where the posterior P_{T_{a-1}/T_{a-1}} is
meant (the derivation in appendix B propagates the corrected error). The inverse is
a pseudo-inverse so that R = 0 with a singular prior (full noiseless measurement,
section 4.4.1) still gives the minimum-variance gain.

Everything is batched over leading axes: a stack of M schedules is one call.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import StochasticPlant


def matrix_powers(A: np.ndarray, N: int) -> np.ndarray:
    """A^0 .. A^N stacked, shape (N+1, n, n)."""
    out = np.empty((N + 1,) + A.shape)
    out[0] = np.eye(A.shape[0])
    for k in range(N):
        out[k + 1] = A @ out[k]
    return out


def noise_gramians(plant: StochasticPlant) -> np.ndarray:
    """G_d = sum_{i=0}^{d-1} A^i G A'^i for d = 0..N: process noise collected over d steps."""
    Ak = matrix_powers(plant.A, plant.N)
    terms = Ak[:-1] @ plant.G @ np.swapaxes(Ak[:-1], -1, -2)
    return np.concatenate([np.zeros((1, plant.n, plant.n)), np.cumsum(terms, axis=0)])


def propagate(plant: StochasticPlant, P: np.ndarray, d) -> np.ndarray:
    """Covariance d steps ahead without measurement (eq 4.21; eq 4.6 from P0).

    ``d`` may be an integer array broadcasting against P's leading axes.
    """
    d = np.asarray(d, dtype=int)
    Ad = matrix_powers(plant.A, plant.N)[d]
    return Ad @ P @ np.swapaxes(Ad, -1, -2) + noise_gramians(plant)[d]


def prior_covariance(plant: StochasticPlant, T) -> np.ndarray:
    """P_T of eq 4.6: the covariance at T when no measurement was taken before T."""
    return propagate(plant, plant.P0, T)


def innovation_covariance(plant: StochasticPlant, P: np.ndarray) -> np.ndarray:
    """S = C P C' + R."""
    return plant.C @ P @ plant.C.T + plant.R


def kalman_gain(plant: StochasticPlant, P: np.ndarray) -> np.ndarray:
    """K = P C' [C P C' + R]^+ (eq 4.4), batched over P's leading axes."""
    S = innovation_covariance(plant, P)
    return P @ plant.C.T @ np.linalg.pinv(S, hermitian=True)


def measurement_update(plant: StochasticPlant, P: np.ndarray):
    """(K, P_post) with P_post = P - K C P (eq 4.20), symmetrised against round-off."""
    K = kalman_gain(plant, P)
    post = P - K @ plant.C @ P
    return K, 0.5 * (post + np.swapaxes(post, -1, -2))


@dataclass(frozen=True)
class ScheduleCovariances:
    """Filter covariances along measurement schedules; leading axis M = schedules.

    times (M, a); priors, posteriors (M, a, n, n); gains (M, a, n, p);
    final (M, n, n) = covariance of x(N) - E[x(N) | measurements], i.e. the final
    error if the inputs after T_a cancel the estimated deviation exactly (eq 4.13).
    """

    times: np.ndarray
    priors: np.ndarray
    posteriors: np.ndarray
    gains: np.ndarray
    final: np.ndarray


def _check_times(plant: StochasticPlant, times: np.ndarray) -> np.ndarray:
    times = np.atleast_2d(np.asarray(times, dtype=int))
    if times.shape[1] == 0:
        raise ValueError("a schedule needs at least one measurement time")
    if np.any(np.diff(times, axis=1) <= 0):
        raise ValueError("measurement times must be strictly increasing")
    if times.min() < 0 or times.max() > plant.N - 1:
        raise ValueError(f"measurement times must lie in 0..{plant.N - 1}")
    return times


def schedule_covariances(plant: StochasticPlant, times) -> ScheduleCovariances:
    """Run eqs 4.6, 4.20, 4.21 along each schedule (row of ``times``), all rows at once."""
    times = _check_times(plant, times)
    M, a = times.shape
    priors, posts, gains = [], [], []
    P, last = np.broadcast_to(plant.P0, (M, plant.n, plant.n)), np.zeros(M, dtype=int)
    for j in range(a):
        P = propagate(plant, P, times[:, j] - last)          # eq 4.6 (j = 0) / eq 4.21
        K, post = measurement_update(plant, P)                # eq 4.20
        priors.append(P), gains.append(K), posts.append(post)
        P, last = post, times[:, j]
    final = propagate(plant, P, plant.N - last)
    return ScheduleCovariances(times, np.stack(priors, 1), np.stack(posts, 1),
                               np.stack(gains, 1), final)


def estimate_update(plant: StochasticPlant, xhat: np.ndarray, y: np.ndarray,
                    K: np.ndarray) -> np.ndarray:
    """x_hat(T/T) = x_hat(T) + K (y - C x_hat(T)) (eq 4.4), rows = Monte-Carlo samples.

    ``y`` is the measurement C x(T) + v(T); xhat (S, n), y (S, p), K (n, p).
    """
    return xhat + (y - xhat @ plant.C.T) @ K.T


def predict(plant: StochasticPlant, xhat: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Estimate after applying inputs u(0..d-1) in volts (eqs 4.3, 4.5, 4.7).

    A^d x_hat + sum_i A^{d-1-i} B u(i); xhat (S, n) or (n,), u (d,) or (S, d).
    """
    u = np.asarray(u, dtype=float)
    d = u.shape[-1]
    Ak = matrix_powers(plant.A, d)
    gamma = control_matrix(plant, d, Ak)
    return xhat @ Ak[d].T + u @ gamma.T


def control_matrix(plant: StochasticPlant, d: int, Ak: np.ndarray | None = None) -> np.ndarray:
    """[A^{d-1} B, ..., A B, B], shape (n, d): the effect of d inputs on the state d steps on."""
    Ak = matrix_powers(plant.A, d) if Ak is None else Ak
    return np.stack([Ak[d - 1 - i] @ plant.B for i in range(d)], axis=1) if d else \
        np.zeros((plant.n, 0))


def estimate_distribution(plant: StochasticPlant, times, u_nominal) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of x_hat(T_a/T_a) under the nominal inputs (eq 4.19, step 3).

    Mean: A^{T_a} x0 + sum A^{T_a-1-i} B u(i) (eq 4.19 has x0 = 0). Covariance: by the
    orthogonality of the estimate and its error, Cov(x(T_a)) - P_{T_a/T_a}, where
    Cov(x(T_a)) is the open-loop state covariance (eq 4.6 without any measurement).
    These are the samples the thesis draws to check assumption 4.12.
    """
    cov = schedule_covariances(plant, times)
    Ta = int(cov.times[0, -1])
    u = np.asarray(u_nominal, dtype=float)[:Ta]
    mean = predict(plant, plant.x0, u)
    return mean, prior_covariance(plant, Ta) - cov.posteriors[0, -1]

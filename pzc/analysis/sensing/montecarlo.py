"""Monte Carlo of the linear closed loop with unconstrained inputs: the reference case.

With real-valued inputs the update at T_u can cancel the estimated final deviation
exactly (assumption 4.12 holds with equality as soon as N - T_u >= n and the plant is
controllable), so the sample mean of the weighted final error must converge to the
reduced objective of eq B.4. The on-off (integer) re-solver replaces
:func:`cancelling_inputs`; everything else of this loop stays.

All samples run at once: states and estimates are (S, n) arrays.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kalman import control_matrix, estimate_update, matrix_powers, schedule_covariances
from .model import StochasticPlant


def cancelling_inputs(plant: StochasticPlant, xhat: np.ndarray, T_u: int) -> np.ndarray:
    """Minimum-norm real inputs u(T_u..N-1) with A^{N-T_u} xhat + sum A^{N-1-i} B u(i) = x_d.

    This is eq 4.11 solved exactly (least squares if N - T_u < n); (S, N - T_u) volts.
    """
    d = plant.N - T_u
    gamma = control_matrix(plant, d)
    miss = plant.x_d - xhat @ matrix_powers(plant.A, d)[d].T
    return miss @ np.linalg.pinv(gamma).T


class WeightedErrors:
    """Mean and standard error of the per-sample weighted final error ``weighted``."""

    weighted: np.ndarray

    @property
    def mean(self) -> float:
        return float(self.weighted.mean())

    @property
    def standard_error(self) -> float:
        return float(self.weighted.std(ddof=1) / np.sqrt(len(self.weighted)))


@dataclass(frozen=True)
class MonteCarloResult(WeightedErrors):
    final_error: np.ndarray   # (S, n): x(N) - x_d
    weighted: np.ndarray      # (S,): (x(N) - x_d)' W (x(N) - x_d)


def _noise(rng, cov: np.ndarray, size) -> np.ndarray:
    return rng.multivariate_normal(np.zeros(cov.shape[0]), cov, size=size, method="eigh")


def linear_closed_loop(plant: StochasticPlant, times, samples: int, rng=None,
                       u_nominal=None, update_time: int | None = None) -> MonteCarloResult:
    """Simulate eq 4.1 with the intermittent filter and one unconstrained update.

    Inputs are ``u_nominal`` (volts, default all 0) until the update time (default
    the last measurement time), then :func:`cancelling_inputs`. Measurements after
    the update are not allowed (they could not act on the inputs).
    """
    rng = np.random.default_rng(rng)
    times = [int(t) for t in np.ravel(times)]
    gains = schedule_covariances(plant, times).gains[0]
    T_u = times[-1] if update_time is None else int(update_time)
    if T_u < times[-1]:
        raise ValueError("the update must come at or after the last measurement")
    u = np.zeros((samples, plant.N))
    if u_nominal is not None:
        u[:] = np.asarray(u_nominal, dtype=float)
    x = plant.x0 + _noise(rng, plant.P0, samples)
    xhat = np.broadcast_to(plant.x0, x.shape).copy()
    for k in range(plant.N):
        if k in times:
            y = x @ plant.C.T + _noise(rng, plant.R, samples)
            xhat = estimate_update(plant, xhat, y, gains[times.index(k)])   # eq 4.4
        if k == T_u:
            u[:, k:] = cancelling_inputs(plant, xhat, k)
        w = _noise(rng, plant.Q, samples)
        x = x @ plant.A.T + u[:, k:k + 1] * plant.B + w @ plant.Bw.T        # eq 4.1
        xhat = xhat @ plant.A.T + u[:, k:k + 1] * plant.B                   # eq 4.3 / 4.5
    err = x - plant.x_d
    return MonteCarloResult(err, np.einsum("si,ij,sj->s", err, plant.W, err))

"""The reduced objective of section 4.2: choose measurement times without the inputs.

Under assumption 4.12 (the inputs after the last measurement cancel the estimated
deviation), the expected weighted final error depends on the measurement times alone.
For a schedule T_1 < ... < T_a (appendix B, eq B.4; eqs 4.14 / A.4 for a = 1)::

    J(T_1..T_a) = trace W { A^N P0 A'^N + sum_{i=0}^{N-1} A^{N-1-i} G A'^{N-1-i}
                            - sum_j A^{N-T_j} P_{T_j} C' [C P_{T_j} C' + R]^-1 C P_{T_j} A'^{N-T_j} }

where G = Bw Q Bw' and P_{T_j} is the *intermittent* prior: the covariance at T_j given
the measurements at T_1..T_{j-1} (eqs 4.20, 4.21), not the no-measurement covariance of
eq 4.6. With that P_{T_j} the sum is exact: the final covariance
A^{N-T_a} P_{T_a/T_a} A'^{N-T_a} + G_{N-T_a} unrolls through 4.20/4.21 into the
open-loop covariance minus one term per measurement (``tests`` check this identity).
Eqs 4.16 / 4.18 print the same sum but drop the transposes on A^N and A^{N-T_j}; B.4 and
4.14 carry them. If one read 4.18's P_{T_j} as eq 4.6 for every j, each measurement
would be credited with the full open-loop uncertainty and the reductions would be
double counted (docs/sensing.md gives the numbers).

W weights the final error (trace(W Sigma)); W = I is eq 4.2 literally.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .kalman import matrix_powers, noise_gramians, propagate, schedule_covariances
from .model import StochasticPlant


def open_loop_final_covariance(plant: StochasticPlant) -> np.ndarray:
    """A^N P0 A'^N + sum_i A^{N-1-i} G A'^{N-1-i}: the first two terms of eq 4.14 / B.4."""
    return propagate(plant, plant.P0, plant.N)


def measurement_reductions(plant: StochasticPlant, times) -> np.ndarray:
    """A^{N-T_j} P_{T_j} C' S_j^-1 C P_{T_j} A'^{N-T_j} for every schedule and j, (M, a, n, n).

    K_j C P_{T_j} = P_{T_j} C' S_j^-1 C P_{T_j}: the covariance removed at T_j, carried
    to the final time.
    """
    cov = schedule_covariances(plant, times)
    AN = matrix_powers(plant.A, plant.N)[plant.N - cov.times]
    removed = cov.gains @ plant.C @ cov.priors
    return AN @ removed @ np.swapaxes(AN, -1, -2)


def reduced_covariance(plant: StochasticPlant, times) -> np.ndarray:
    """Final-error covariance of eq B.4 (before the trace), (M, n, n)."""
    return open_loop_final_covariance(plant) - measurement_reductions(plant, times).sum(axis=1)


def weighted_trace(W: np.ndarray, Sigma: np.ndarray) -> np.ndarray:
    """trace(W Sigma) over the last two axes."""
    return np.einsum("ij,...ji->...", W, Sigma)


def reduced_objective(plant: StochasticPlant, times) -> np.ndarray:
    """J of eq B.4 (eq 4.14 for one time per row), weighted by W, one value per schedule."""
    return weighted_trace(plant.W, reduced_covariance(plant, times))


@dataclass(frozen=True)
class ScheduleScan:
    """The reduced objective for every schedule of a scan and its minimiser."""

    times: np.ndarray       # (M, a), rows in lexicographic order
    objective: np.ndarray   # (M,)

    @property
    def best_index(self) -> int:
        return int(np.argmin(self.objective))

    @property
    def best_times(self) -> tuple[int, ...]:
        return tuple(int(t) for t in self.times[self.best_index])

    @property
    def best_value(self) -> float:
        return float(self.objective[self.best_index])

    def value(self, *times: int) -> float:
        """The objective of one schedule of the scan."""
        hit = np.flatnonzero((self.times == np.asarray(times)).all(axis=1))
        if hit.size == 0:
            raise KeyError(f"schedule {times} is not in this scan")
        return float(self.objective[hit[0]])


def all_schedules(N: int, a: int, earliest: int = 0, latest: int | None = None) -> np.ndarray:
    """All T_1 < ... < T_a in earliest..latest (default N-1), shape (M, a)."""
    latest = N - 1 if latest is None else latest
    combos = itertools.combinations(range(earliest, latest + 1), a)
    return np.array(list(combos), dtype=int).reshape(-1, a)


def scan(plant: StochasticPlant, a: int = 1, earliest: int = 0,
         latest: int | None = None, batch: int = 20000) -> ScheduleScan:
    """Reduced objective for every a-subset of measurement times, batched numpy math.

    ``latest`` bounds the last measurement time, e.g. N - n to leave the n input steps
    an update needs (the thesis moves 18/24 to 17/23 for that reason in 4.4.2.3).
    """
    times = all_schedules(plant.N, a, earliest, latest)
    if len(times) == 0:
        raise ValueError(f"no schedule of {a} times in {earliest}..{latest}")
    parts = [reduced_objective(plant, times[s:s + batch]) for s in range(0, len(times), batch)]
    return ScheduleScan(times, np.concatenate(parts))


def single_measurement_curve(plant: StochasticPlant) -> np.ndarray:
    """Eq 4.14 / A.4 for T_l = 0..N-1 (Fig 4.3)."""
    return scan(plant, 1).objective


def full_measurement_curve(plant: StochasticPlant) -> np.ndarray:
    """Eq 4.22 for T_l = 0..N-1: trace W sum_{i=T_l}^{N-1} A^{N-1-i} G A'^{N-1-i} (Fig 4.2).

    With C = I and R = 0 the measurement removes all uncertainty at T_l, so only the
    disturbances after it remain: G_{N-T_l} in :func:`~.kalman.noise_gramians`.
    The curve keeps falling up to N-1; the rise after step 21 in Fig 4.2 comes from the
    on-off inputs (too few steps left to correct), which this formula does not see.
    """
    T = np.arange(plant.N)
    return weighted_trace(plant.W, noise_gramians(plant)[plant.N - T])

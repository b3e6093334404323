"""Monte Carlo of the on-off closed loop with integer re-optimisation (thesis 4.3, step 3).

The loop of :func:`pzc.analysis.sensing.montecarlo.linear_closed_loop` with the
unconstrained update replaced by the exact integer one: at each update time T_u the
remaining inputs u(T_u..N-1) ∈ {0, u_on} minimise the *estimated* weighted final error
(eq 4.7), solved for all samples at once by :class:`pzc.analysis.sensing_solve.Resolver`
(one KD-tree query per sample; meet-in-the-middle for long remainders). Besides the
true final error (eq 4.2) it records the assumption term of eq 4.12 — the estimated
final error the update leaves — so that step 3 can compare it with the reduced
objective of step 2.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from pzc.analysis.sensing_solve import Resolver

from .kalman import estimate_update, schedule_covariances
from .model import StochasticPlant
from .montecarlo import WeightedErrors, _noise


@dataclass(frozen=True)
class OnOffMonteCarlo(WeightedErrors):
    measurement_times: tuple[int, ...]
    update_times: tuple[int, ...]
    weighted: np.ndarray  # (S,): true (x(N) - x_d)' W (x(N) - x_d), eq 4.2
    assumption: np.ndarray  # (S,): estimated final error after the last update, eq 4.12
    updates: np.ndarray  # (S, N - T_last): the inputs chosen at the last update (0/1)
    estimates: np.ndarray  # (S, n): x̂(T_u) at the last update, what that update minimised from
    problems: int  # integer problems solved (samples x updates)
    method: str  # which exact re-solver ran
    states: Optional[np.ndarray] = None  # (S, N+1, n) with record=True
    sequences: Optional[np.ndarray] = None  # (S, N) 0/1: what each sample applied
    warnings: tuple = ()  # what a solver library warned about the updates: [{source, message, steps}]

    def switching(self) -> tuple[float, float]:
        """Mean chargings (off -> on) and switches per sample of the applied sequences,
        counted from the off level before step 0 (the energy side of thesis 4.5)."""
        full = np.hstack([np.zeros((len(self.sequences), 1), dtype=np.int8), self.sequences.astype(np.int8)])
        steps = np.diff(full, axis=1)
        return float((steps == 1).sum(axis=1).mean()), float((steps != 0).sum(axis=1).mean())

    @property
    def assumption_mean(self) -> float:
        return float(self.assumption.mean())


@dataclass(frozen=True)
class Draws:
    """The random numbers of one Monte Carlo: the open and the closed loops use the same
    ones, so their difference is the feedback's, not the samples'."""

    x0: np.ndarray  # (S, n) initial states
    w: np.ndarray  # (N, S, k) process noise
    v: np.ndarray  # (N, S, p) measurement noise (used at the measurement times)


def draws(plant: StochasticPlant, samples: int, rng=None) -> Draws:
    rng = np.random.default_rng(rng)
    x0 = plant.x0 + _noise(rng, plant.P0, samples)
    w = _noise(rng, plant.Q, (plant.N, samples))
    v = _noise(rng, plant.R, (plant.N, samples))
    return Draws(x0, w, v)


def onoff_closed_loop(plant: StochasticPlant, times: Sequence[int], u_nominal, samples: int,
                      rng=None, update_times: Optional[Sequence[int]] = None,
                      max_rises: Optional[int] = None, record: bool = False,
                      resolver_for=None) -> OnOffMonteCarlo:
    """Simulate eq 4.1 with the intermittent filter and integer updates.

    ``u_nominal`` is the open-loop 0/1 sequence of step 1; ``update_times`` default to
    the last measurement time (a single update); each must come at or after the first
    measurement. ``max_rises`` bounds the external chargings after an update. ``rng``
    is a seed or Generator for :func:`draws`, or a :class:`Draws` to reuse.
    ``record`` keeps every state trajectory (for the time-response plots).
    ``resolver_for(T_u, samples)`` may supply the re-solver of an update (default: the
    exact tables of :mod:`pzc.analysis.sensing_solve`).
    """
    from pzc.solvers.quiet import by_step

    d = rng if isinstance(rng, Draws) else draws(plant, samples, rng)
    samples = len(d.x0)
    times = [int(t) for t in times]
    updates = sorted(int(t) for t in (update_times if update_times is not None else times[-1:]))
    if updates and updates[0] < times[0]:
        raise ValueError("an update before the first measurement has nothing to act on")
    gains = schedule_covariances(plant, times).gains[0]
    resolvers = {T: (resolver_for(T, samples) if resolver_for else
                     Resolver(plant.A, plant.B, plant.u_on, plant.W, plant.N - T, plant.x_d,
                              max_rises=max_rises, samples_hint=samples)) for T in updates}
    bits = np.tile(np.asarray(u_nominal, dtype=np.uint8), (samples, 1))
    x = d.x0.copy()
    xhat = np.broadcast_to(plant.x0, x.shape).copy()
    assumption = np.zeros(samples)
    at_update = xhat.copy()
    method, warned = "", []
    path = [x] if record else None
    for k in range(plant.N):
        if k in times:
            y = x @ plant.C.T + d.v[k]
            xhat = estimate_update(plant, xhat, y, gains[times.index(k)])  # eq 4.4
        if k in resolvers:
            prev = bits[:, k - 1] if k else np.zeros(samples, dtype=np.uint8)
            res = resolvers[k].solve(xhat, prev=prev)  # eq 4.7, exact over {0, 1}
            bits[:, k:] = res.sequences
            assumption, method, at_update = res.errors, res.method, xhat.copy()
            warned.append((k, res.warnings))
        u = bits[:, k:k + 1] * plant.u_on
        x = x @ plant.A.T + u * plant.B + d.w[k] @ plant.Bw.T  # eq 4.1
        xhat = xhat @ plant.A.T + u * plant.B  # eq 4.3 / 4.5
        if record:
            path.append(x)
    err = x - plant.x_d
    last = updates[-1] if updates else plant.N
    return OnOffMonteCarlo(tuple(times), tuple(updates), np.einsum("si,ij,sj->s", err, plant.W, err),
                           assumption, bits[:, last:], at_update, samples * len(updates), method,
                           np.stack(path, axis=1) if record else None, bits.copy(), tuple(by_step(warned)))


def open_loop(plant: StochasticPlant, u_nominal, samples: int, rng=None, record: bool = False):
    """The weighted final error of the nominal sequence on the disturbed plant (no
    feedback), on the same random numbers as :func:`onoff_closed_loop` with that ``rng``;
    with ``record`` also the trajectories (S, N+1, n)."""
    d = rng if isinstance(rng, Draws) else draws(plant, samples, rng)
    u = np.asarray(u_nominal, dtype=float) * plant.u_on
    x, path = d.x0.copy(), [d.x0]
    for k in range(plant.N):
        x = x @ plant.A.T + u[k] * plant.B + d.w[k] @ plant.Bw.T
        path.append(x)
    err = x - plant.x_d
    weighted = np.einsum("si,ij,sj->s", err, plant.W, err)
    return (weighted, np.stack(path, axis=1)) if record else weighted

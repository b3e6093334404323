"""Exact re-solves through the compiler, for remainders the enumeration tables cannot take.

The KD-tree tables and the meet-in-the-middle search of
:mod:`pzc.analysis.sensing_solve` are exact up to 40 remaining steps. Beyond that each
sample's update is solved as its own ``minimize error`` task (eq 4.7): the step-1
task re-targeted — start at the estimate x̂(T_u), N − T_u steps, the level the sample
is on, the final lines as weighted targets — lowered to the IR and given to the exact
route step 1 takes beyond the enumeration and the KD-tree search (the outer
approximation on HiGHS, :data:`pzc.analysis.sensing.step_one.FALLBACK`; ``backend``
may name another, e.g. ``osqp`` for its branch and bound). Seconds per sample instead
of microseconds, so the samples can run in parallel (``workers``/``scheduler``). An
update the back end did not prove optimal is kept (it is feasible and checked) and
counted in ``method``; one without a sequence raises :class:`ResolveFailed`.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from pzc.analysis.sensing_solve.resolve import Resolution
from pzc.task.plant import DiscreteTask

from .step_one import FALLBACK


class ResolveFailed(RuntimeError):
    """A per-sample re-solve returned no sequence (the message names the update)."""


@dataclass
class MilpResolver:
    discrete: DiscreteTask  # step 1's task (its plant, circuit and final lines)
    T_u: int
    backend: str = FALLBACK
    workers: int = 1
    scheduler: Optional[str] = None

    @property
    def method(self) -> str:
        return f"milp ({self.backend}, one task per sample)"

    def solve(self, xhat_batch, prev=0) -> Resolution:
        from pzc.util.parallel import parallel_map

        xhat = np.atleast_2d(np.asarray(xhat_batch, dtype=float))
        prev = np.broadcast_to(np.asarray(prev, dtype=int), (len(xhat),))
        items = list(zip(xhat, prev))
        found = parallel_map(_one, items, args=(self.discrete, self.T_u, self.backend),
                             workers=self.workers, scheduler=self.scheduler)
        seqs = np.array([f[0] for f in found], dtype=np.uint8).reshape(len(xhat), -1)
        unproved = sum(not f[2] for f in found)
        method = self.method if not unproved else \
            f"{self.method}; {unproved} of {len(found)} update(s) not proved optimal"
        return Resolution(seqs, np.array([f[1] for f in found]), method)


def remaining_task(discrete: DiscreteTask, T_u: int, xhat: np.ndarray, prev_on: int) -> DiscreteTask:
    """The update at T_u as a task of its own: minimise the weighted final error from x̂."""
    volts = discrete.voltages
    start = int(np.argmax(volts)) if prev_on else int(np.argmin(volts))
    final = tuple(replace(r, tolerance=np.inf, weight=r.weight if r.weight is not None else 1.0)
                  for r in discrete.final)
    return replace(discrete, name=f"{discrete.name}@{T_u}", steps=discrete.steps - T_u, x0=xhat,
                   initial_level=discrete.levels[start], final=final, objective="error",
                   charge_limit=None, scenarios=())


def _one(item, discrete: DiscreteTask, T_u: int, backend: str):
    """(0/1 sequence, estimated weighted final error, proved optimal) of one sample's update."""
    from pzc.solvers import BackendRefused, SolveOptions, get_backend
    from pzc.lower.levels import lower  # bridge: goes with DiscreteTask
    from pzc.ir import Status

    xhat, prev = item
    task = remaining_task(discrete, T_u, xhat, int(prev))
    lowered = lower(task)
    try:
        sol = get_backend(backend).solve(lowered.ir, task, SolveOptions())
    except BackendRefused as exc:
        raise ResolveFailed(f"the update at step {T_u} ({task.steps} steps left): {backend} "
                            f"refused it: {exc}") from None
    if not sol.status.has_solution or (sol.levels is None and sol.x is None):
        raise ResolveFailed(f"the update at step {T_u} ({task.steps} steps left): {backend} "
                            f"returned {sol.status.value}" + (f" ({sol.message})" if sol.message else ""))
    levels = lowered.invert(sol).levels
    bits = (task.voltages[np.asarray(levels, int)] > 0).astype(np.uint8)
    finals = task.free_response() + task.input_map() @ task.voltages[np.asarray(levels, int)]
    err = sum(r.weight * (finals[r.signal] - r.target) ** 2 for r in task.final)
    return bits, float(err), sol.status == Status.OPTIMAL

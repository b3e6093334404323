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
counted in ``method``; one without a sequence raises :class:`ResolveFailed`. Each
sample's solve runs with the solver libraries' output captured (:mod:`pzc.solvers.quiet`);
their warnings, each once, are the Resolution's ``warnings``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from pzc.analysis.sensing_solve.resolve import Resolution
from pzc.task.switched import Objective, SwitchedTask

from .step_one import FALLBACK


class ResolveFailed(RuntimeError):
    """A per-sample re-solve returned no sequence (the message names the update)."""


@dataclass
class MilpResolver:
    level_task: SwitchedTask  # step 1's task (its plant, circuit and final lines)
    T_u: int
    backend: str = FALLBACK
    workers: int = 1
    scheduler: Optional[str] = None

    @property
    def method(self) -> str:
        return f"milp ({self.backend}, one task per sample)"

    def solve(self, xhat_batch, prev=0) -> Resolution:
        from pzc.solvers.quiet import by_step
        from pzc.util.parallel import parallel_map

        xhat = np.atleast_2d(np.asarray(xhat_batch, dtype=float))
        prev = np.broadcast_to(np.asarray(prev, dtype=int), (len(xhat),))
        items = list(zip(xhat, prev))
        found = parallel_map(_one, items, args=(self.level_task, self.T_u, self.backend),
                             workers=self.workers, scheduler=self.scheduler)
        seqs = np.array([f[0] for f in found], dtype=np.uint8).reshape(len(xhat), -1)
        unproved = sum(not f[2] for f in found)
        method = self.method if not unproved else \
            f"{self.method}; {unproved} of {len(found)} update(s) not proved optimal"
        warned = [{"source": w["source"], "message": w["message"]}
                  for w in by_step((0, f[3]) for f in found)]
        return Resolution(seqs, np.array([f[1] for f in found]), method, tuple(warned))


def remaining_task(task: SwitchedTask, T_u: int, xhat: np.ndarray, prev_on: int) -> SwitchedTask:
    """The update at T_u as a task of its own: minimise the weighted final error from x̂
    (the step-1 task re-targeted: N - T_u steps from the highest level when the sample is
    on, else the lowest; robust scenario loads and the charge limit dropped)."""
    volts = task.mode_values()[:, task.actuators[0].node]
    start = int(np.argmax(volts)) if prev_on else int(np.argmin(volts))
    actuator = task.actuators[0]
    final = tuple(replace(r, tolerance=np.inf, weight=r.weight if r.weight is not None else 1.0)
                  for r in actuator.final)
    return replace(task, name=f"{task.name}@{T_u}", steps=task.steps - T_u,
                   loads=(replace(actuator, x0=np.asarray(xhat, float), final=final),),
                   initial_mode=task.mode_names[start], c0=task.modes[start].b.copy(),
                   objective=Objective.ERROR, charge_limit=None)


def _one(item, task: SwitchedTask, T_u: int, backend: str):
    """(0/1 sequence, estimated weighted final error, proved optimal, the solver libraries'
    warnings) of one sample's update."""
    from pzc.solvers import BackendRefused, SolveOptions, get_backend
    from pzc.solvers.quiet import solver_output_captured
    from pzc.lower import lower
    from pzc.ir import Status

    xhat, prev = item
    task = remaining_task(task, T_u, xhat, int(prev))
    lowered = lower(task)
    try:
        with solver_output_captured() as warned:
            sol = get_backend(backend).solve(lowered.ir, task, SolveOptions())
    except BackendRefused as exc:
        raise ResolveFailed(f"the update at step {T_u} ({task.steps} steps left): {backend} "
                            f"refused it: {exc}") from None
    if not sol.status.has_solution or (sol.levels is None and sol.x is None):
        raise ResolveFailed(f"the update at step {T_u} ({task.steps} steps left): {backend} "
                            f"returned {sol.status.value}" + (f" ({sol.message})" if sol.message else ""))
    levels = np.asarray(lowered.invert(sol).levels, int)
    bits = (task.run(levels)[:, task.actuators[0].node] > 0).astype(np.uint8)
    err = task.final_error(task.final_signals(levels, task.actuators))
    return bits, float(err), sol.status == Status.OPTIMAL, warned

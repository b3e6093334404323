"""Step 1 of the sensor-scheduling strategy (thesis 4.3): the open-loop sequence, and
which exact solver computes it.

``minimize error`` (eq 4.17) has no horizon limit, but the enumeration back end refuses
tasks past ~26 steps on an on-off circuit (2^26 head-tail pairs in its exhaustive
join). ``--backend auto`` therefore picks, for ``minimize error``:

1. ``enumerate`` while it accepts the task (its refusal is decided by path and pair
   counts, deterministically, before any search);
2. beyond that, ``kdtree``: the KD-tree meet-in-the-middle search of the Monte Carlo's
   updates (:mod:`pzc.analysis.sensing_solve`), which is eq 4.7 itself for x̂ = x(0)
   and exact up to 40 steps, when the task is what it solves: two levels with every
   transition legal, target-only final lines, no charge limit;
3. otherwise the outer approximation on HiGHS (backend ``highs``), exact for a convex
   objective and without a horizon limit.

Measured on examples/sensing.pzs `single` with a longer horizon (docs/sensing.md):
``kdtree`` 0.4 s at 30 steps and ~19 s at 40; on the printed target the outer
approximation ends at its deterministic node budget (``feasible`` with the gap, 14-19 s
at 25-45 steps), and the OSQP branch and bound stopped at its node limit at 25 steps.
``minimize energy`` (thesis 4.5) goes to ``highs``, a MILP.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from pzc.ir import Solution, Status

AUTO = "auto"
KDTREE = "kdtree"
#: the exact route beyond the enumeration's and the KD-tree's reach
FALLBACK = "highs"


def step_one_backends() -> list[str]:
    """What ``pzc schedule --backend`` accepts."""
    from pzc.solvers import backend_names

    return [AUTO, KDTREE] + backend_names()


class StepOneFailed(RuntimeError):
    """Step 1 has no checked sequence: the chosen solver refused the task or failed;
    the message says why (``pzc schedule`` exits 1 with it)."""


@dataclass(frozen=True)
class StepOne:
    backend: str  # the route that ran (a back-end name or "kdtree")
    solution: Solution
    levels: Optional[np.ndarray]
    reason: str  # why this route ran (for the report)


def kdtree_misfit(task) -> str:
    """Why the KD-tree search cannot solve step 1 of ``task`` (a level task) ("" when it can)."""
    from pzc.analysis.sensing_solve import MAX_MITM_M
    from pzc.solvers.final_error import FinalError

    if task.objective != "error":
        return "it minimises the final error only (the task has `minimize energy`)"
    if task.charge_limit is not None:
        return "it has no charge limit"
    if any(row.is_box for row in task.actuators[0].final):
        return "it takes target-only final lines (the task has a final box)"
    et = FinalError(task)
    if et.L != 2 or not np.isfinite(et.legal_cost).all():
        return "it needs two levels with every transition legal"
    if task.steps > MAX_MITM_M:
        return f"it is limited to {MAX_MITM_M} steps (the task has {task.steps})"
    return ""


def solve_kdtree(task, plant) -> Solution:
    """Eq 4.7 from x(0) over all N steps by the exact KD-tree meet-in-the-middle search;
    the error is recomputed from the level sequence (FinalError, as enumerate does)."""
    import time

    from pzc.analysis.sensing_solve import Resolver
    from pzc.solvers.final_error import FinalError

    misfit = kdtree_misfit(task)
    if misfit:
        raise StepOneFailed(f"kdtree cannot solve step 1 of task '{task.name}': {misfit}")
    t0 = time.perf_counter()
    found = Resolver(plant.A, plant.B, plant.u_on, plant.W, plant.N, plant.x_d,
                     samples_hint=1).solve(plant.x0[None, :])
    voltages = task.mode_values()[:, task.actuators[0].node]  # the actuator's level voltages
    on, off = int(np.argmax(voltages)), int(np.argmin(voltages))
    levels = np.where(found.sequences[0] == 1, on, off).astype(int)
    error = float(FinalError(task).sequence_error(levels))
    return Solution(Status.OPTIMAL, objective=error, bound=error, levels=levels,
                    solver=f"kdtree ({found.method})", solve_s=time.perf_counter() - t0,
                    message="exact: every one of the 2^N sequences is covered by the "
                            "meet-in-the-middle nearest-neighbour search",
                    info={"method": found.method})


def solve_step_one(compiled, plant, backend: str = AUTO) -> StepOne:
    """Step 1 on the route ``backend`` names, or on the fastest exact one (``auto``).
    Raises :class:`StepOneFailed` when an explicitly chosen route cannot take the task."""
    import pzc.pipeline as api
    from pzc.solvers import BackendRefused, BackendUnavailable

    task = compiled.switched
    if backend == KDTREE:
        sol = solve_kdtree(task, plant)
        return StepOne(KDTREE, sol, sol.levels, "chosen with --backend")
    if backend != AUTO:
        try:
            sol, levels = api.solve(compiled, backend)
        except BackendUnavailable as exc:
            raise StepOneFailed(f"{backend} is not available for step 1: {exc}") from None
        except BackendRefused as exc:
            raise StepOneFailed(f"{backend} refused step 1: {exc}\nhelp: the default "
                                f"`--backend {AUTO}` goes on to an exact route that takes "
                                "this horizon") from None
        return StepOne(backend, sol, levels, "chosen with --backend")
    if task.objective != "error":
        sol, levels = api.solve(compiled, FALLBACK)
        return StepOne(FALLBACK, sol, levels, "minimize energy is a MILP: HiGHS")
    try:
        sol, levels = api.solve(compiled, "enumerate")
        return StepOne("enumerate", sol, levels, "the horizon is within the enumeration's limits")
    except BackendRefused as exc:
        refused = f"enumerate refused ({exc})"
    misfit = kdtree_misfit(task)
    if not misfit:
        sol = solve_kdtree(task, plant)
        return StepOne(KDTREE, sol, sol.levels, f"{refused}; the exact KD-tree "
                       "meet-in-the-middle search takes up to 40 steps")
    sol, levels = api.solve(compiled, FALLBACK)
    return StepOne(FALLBACK, sol, levels, f"{refused}; kdtree does not apply ({misfit}); "
                   "the outer approximation on HiGHS (exact, no horizon limit)")

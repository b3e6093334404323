"""The shortest horizon at which a task's final boxes can be met (thesis 3.3.6, issue 3
item 5): "certain goals which were obtainable ... may not be feasible when two actuators
are combined", so when the asked horizon is infeasible the report names the smallest
number of steps (same sample time) that is.

Feasibility at each N is decided exactly: for a :class:`~pzc.task.switched.ModeTask`
by the mode dynamic program in feasibility mode (it stops at the first sequence that
meets every box, and proves infeasibility otherwise); for a Case-1
:class:`~pzc.task.plant.DiscreteTask` by the exact reachable range of each final
signal (``signal_range``, a quick necessary test) and then the exact ``enumerate`` back
end. Horizons are tried in increasing order, so the answer N comes with a proof that
every shorter horizon (from ``min_steps``) is infeasible. Feasibility is not monotone
in N in general (a lightly damped actuator can pass through its box and leave it), which
is why every N is tried rather than bisected.
"""
from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Callable, Optional, Union

from pzc.solvers.base import BackendRefused, SolveOptions

if TYPE_CHECKING:
    from pzc.task.switched import ModeTask
    from pzc.task.plant import DiscreteTask

#: how far beyond the asked horizon the diagnosis's shortest-horizon search looks
HORIZON_SEARCH_FACTOR = 2
HORIZON_SEARCH_BUDGET_S = 20.0
#: the Case-1 search's deterministic work budget: legal paths in one half of the
#: meet-in-the-middle split per horizon tried (the compile's own limit is 2**22; a
#: diagnosis tries up to 2N horizons, so it takes a smaller share; fuzzing found a task
#: whose search ran 49 s at the full limit). A horizon beyond it ends the search with
#: "enumeration too large" in the note, never a guess.
DIAGNOSIS_MAX_HALF_PATHS = 2**16


def _mode_feasible(task, options: SolveOptions) -> bool:
    from pzc.solvers.dp_circuit import solve_circuit

    sol = solve_circuit(task, options, feasible_only=True)
    return sol.status.has_solution


def _discrete_feasible(task, options: SolveOptions) -> bool:
    from pzc.solvers.enumerate import EnumerateBackend

    # the back end first tests the exact reachable range of every final signal
    # (signal_range) and only then enumerates, here within the diagnosis's own size limit
    sol = EnumerateBackend(max_half_paths=DIAGNOSIS_MAX_HALF_PATHS).solve(None, task, options)
    return sol.status.has_solution


def is_feasible(task, options: SolveOptions = SolveOptions(), solver: Optional[Callable] = None) -> bool:
    """Can the final boxes of ``task`` be met at its own horizon (exactly decided)?"""
    from pzc.task.switched import ModeTask

    if solver is not None:
        return bool(solver(task, options))
    if isinstance(task, ModeTask):
        return _mode_feasible(task, options)
    return _discrete_feasible(task, options)


def shortest_feasible_steps(task: Union["ModeTask", "DiscreteTask"], max_steps: int,
                            solver: Optional[Callable] = None, min_steps: int = 1,
                            options: SolveOptions = SolveOptions()) -> Optional[int]:
    """Smallest N in ``min_steps..max_steps`` (same sample time) at which the task's final
    boxes can be met, or None when none can. ``solver(task, options) -> bool`` replaces
    the default exact feasibility oracle (it must be exact for the answer to be the
    shortest). Refusals of the oracle (state budget, time limit) propagate as
    :class:`~pzc.solvers.base.BackendRefused`: an undecided horizon is never skipped."""
    if max_steps < min_steps:
        return None
    for N in range(int(min_steps), int(max_steps) + 1):
        if is_feasible(replace(task, steps=N), options, solver):
            return N
    return None


def _sample_time(task) -> float:
    from pzc.task.switched import ModeTask

    return task.Ts if isinstance(task, ModeTask) else task.plant.Ts


def shortest_horizon(task: Union["ModeTask", "DiscreteTask"]) -> dict:
    """The infeasibility diagnosis's search for the shortest feasible horizon, for both
    task kinds: ``{"steps": N or None, "horizon_s": ..., "searched_to": N_max, "note": ...}``.
    Looks up to ``max(HORIZON_SEARCH_FACTOR * steps, steps + 5)`` steps; a refusal of the
    exact oracle (too large, or its safety-net time limit) ends the search with
    ``steps`` None and the refusal in ``note``, never with a guessed horizon."""
    limit = max(task.steps * HORIZON_SEARCH_FACTOR, task.steps + 5)
    try:
        n = shortest_feasible_steps(task, limit, options=SolveOptions(time_limit=HORIZON_SEARCH_BUDGET_S))
    except BackendRefused as exc:  # undecided: say which limit stopped the search
        cut = (f"search cut short by its {HORIZON_SEARCH_BUDGET_S:g} s safety time limit: "
               if getattr(exc, "by_clock", False) else "")
        reason = str(exc).split(";")[0]  # the refusal's advice is for a compile, not for this search
        return {"steps": None, "horizon_s": None, "searched_to": limit,
                "note": cut + f"the exact search for a feasible horizon stopped: {reason}"}
    return {"steps": n, "horizon_s": None if n is None else n * _sample_time(task), "searched_to": limit,
            "note": "" if n is not None else f"no horizon up to {limit} steps meets the boxes"}


def shortest_horizon_help(shortest: dict, steps: int) -> list[str]:
    """The ``help:`` lines the diagnosis derives from :func:`shortest_horizon`."""
    n = shortest["steps"]
    if n is not None and n > steps:
        ms = f"{shortest['horizon_s'] * 1e3:.6g} ms"
        return [f"the shortest feasible horizon is {n} steps ({ms}); use `horizon {ms}`"]
    if n is not None and n < steps:
        return [f"{n} steps are feasible but {steps} are not: "
                "the motion passes through the box; try a shorter horizon"]
    return []

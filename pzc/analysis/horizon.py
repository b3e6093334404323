"""The shortest horizon at which a task's final boxes can be met (thesis 3.3.6, issue 3
item 5): "certain goals which were obtainable ... may not be feasible when two actuators
are combined", so when the asked horizon is infeasible the report names the smallest
number of steps (same sample time) that is.

Feasibility at each N is decided exactly: for a :class:`~pzc.compiler.modes.ModeTask`
by the mode dynamic program in feasibility mode (it stops at the first sequence that
meets every box, and proves infeasibility otherwise); for a Case-1
:class:`~pzc.compiler.problem.DiscreteTask` by the exact reachable range of each final
signal (``signal_range``, a quick necessary test) and then the exact ``enumerate`` back
end. Horizons are tried in increasing order, so the answer N comes with a proof that
every shorter horizon (from ``min_steps``) is infeasible. Feasibility is not monotone
in N in general (a lightly damped actuator can pass through its box and leave it), which
is why every N is tried rather than bisected.
"""
from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Callable, Optional, Union

from pzc.backends.base import SolveOptions

if TYPE_CHECKING:
    from pzc.compiler.modes import ModeTask
    from pzc.compiler.problem import DiscreteTask


def _mode_feasible(task, options: SolveOptions) -> bool:
    from pzc.backends.enumerate_modes import solve_modes

    sol = solve_modes(task, options, feasible_only=True)
    return sol.status.has_solution


def _discrete_feasible(task, options: SolveOptions) -> bool:
    from pzc.backends.enumerate import EnumerateBackend

    # the back end first tests the exact reachable range of every final signal
    # (signal_range) and only then enumerates
    sol = EnumerateBackend().solve(None, task, options)
    return sol.status.has_solution


def is_feasible(task, options: SolveOptions = SolveOptions(), solver: Optional[Callable] = None) -> bool:
    """Can the final boxes of ``task`` be met at its own horizon (exactly decided)?"""
    from pzc.compiler.modes import ModeTask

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
    :class:`~pzc.backends.base.BackendRefused`: an undecided horizon is never skipped."""
    if max_steps < min_steps:
        return None
    for N in range(int(min_steps), int(max_steps) + 1):
        if is_feasible(replace(task, steps=N), options, solver):
            return N
    return None

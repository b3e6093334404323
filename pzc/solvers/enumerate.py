"""The ``enumerate`` back end: the exact solvers that work on the task, not on the IR.

It takes a :class:`~pzc.task.switched.SwitchedTask` and hands it to the first search
that accepts it (the way cvxpy picks a solving chain by what a problem is):

* :mod:`pzc.solvers.dp_finite` -- meet in the middle over the legal mode sequences, for
  finite-state tasks (every A_m = 0, :attr:`SwitchedTask.is_finite_state`: circuits with
  fixed levels) with a per-step objective or ``minimize error``;
* :mod:`pzc.solvers.dp_circuit` -- the dynamic program over reachable circuit states
  with branch and bound, for everything else (a continuous circuit state, or the final
  value of a node).

Both prove what they return (``optimal``/``infeasible``) with the acceptance rule of
:mod:`pzc.solvers.exact`, and refuse (:class:`~pzc.solvers.base.BackendRefused`) beyond
their deterministic budgets rather than guess. The IR is ignored.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from pzc.ir import Solution
from pzc.solvers import dp_circuit, dp_finite
from pzc.solvers.base import BackendRefused, SolveOptions, modules_available
from pzc.solvers.exact import check_solver
from pzc.task.switched import SwitchedTask

if TYPE_CHECKING:
    from pzc.ir import IRModel


@dataclass(frozen=True)
class PredictedWork:
    """What the exact search for a task would cost at worst, before running it.

    ``work`` counts what the search's deterministic budget counts: legal half paths of
    the larger half for the meet in the middle (exact, by powers of the mode graph's
    adjacency; the search refuses beyond ``budget``), or, for the circuit DP, the legal
    mode sequences of every length 1..N, the states it would expand if no two ever
    merged and none were pruned (an upper bound; merging and pruning make the real
    count far smaller on circuits: two_actuators hot_start bounds 7.9e11 and expands
    85 k, docs/performance.md). Guards and the charge limit are ignored, so ``work`` is
    never below the real count."""

    solver: str  # the search that would run: dp_finite.SOLVER_NAME or dp_circuit.SOLVER_NAME
    work: float
    budget: int

    @property
    def within_budget(self) -> bool:
        """The search surely finishes within its budget (it can never be refused for size)."""
        return self.work <= self.budget


def predicted_work(task: SwitchedTask) -> PredictedWork:
    """The worst-case work of the exact search :class:`EnumerateBackend` would run on
    ``task``; costs microseconds (a few products of the mode graph's adjacency)."""
    M, N = len(task.modes), int(task.steps)
    succ = task.successors()
    adj = [[int(b in succ[a]) for b in range(M)] for a in range(M)]
    init = task.mode_index(task.initial_mode) if task.initial_mode in task.mode_names else 0
    start = [int(m == init) for m in range(M)]
    if dp_finite.accepts(task):
        if N == 0:
            return PredictedWork(dp_finite.SOLVER_NAME, 1.0, dp_finite.DEFAULT_MAX_HALF_PATHS)
        _, heads, tails, _ = dp_finite._split(adj, init, N)
        return PredictedWork(dp_finite.SOLVER_NAME, float(max(heads, tails)),
                             dp_finite.DEFAULT_MAX_HALF_PATHS)
    total, v = 0, start
    for _ in range(N):
        v = [sum(v[i] * adj[i][j] for i in range(M)) for j in range(M)]
        total += sum(v)
    return PredictedWork(dp_circuit.SOLVER_NAME, float(total), dp_circuit.DEFAULT_MAX_EXPANDED)


class EnumerateBackend:
    name = "enumerate"
    description = ("exact search on the task: meet in the middle over level sequences, or a "
                   "DP over circuit states (short horizons)")
    capabilities = frozenset({"integer", "quadratic", "exact", "task"})
    requires = ("numpy", "scipy")
    default_solver = "meet-in-the-middle"

    def __init__(self, max_half_paths: int = dp_finite.DEFAULT_MAX_HALF_PATHS, probe: int = 8,
                 max_pairs: int = dp_finite.DEFAULT_MAX_PAIRS):
        self.finite = dp_finite.MeetInTheMiddle(max_half_paths, probe, max_pairs)

    def available(self) -> bool:
        return modules_available(self.requires)

    def solve(self, ir: "IRModel", task: SwitchedTask, options: SolveOptions) -> Solution:
        if dp_finite.accepts(task):
            check_solver(options, dp_finite.SOLVER_NAME)
            return self.finite.solve(task, options)
        if dp_circuit.accepts(task):
            check_solver(options, dp_circuit.SOLVER_NAME)
            return dp_circuit.solve_circuit(task, options)
        raise BackendRefused(f"the enumerate back end cannot minimise {task.objective.value!r} on "
                             f"task {task.name!r}: `minimize error` needs a circuit with fixed levels")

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

from typing import TYPE_CHECKING

from pzc.ir import Solution
from pzc.solvers import dp_finite
from pzc.solvers.base import BackendRefused, SolveOptions, modules_available
from pzc.solvers.exact import check_solver
from pzc.task.switched import SwitchedTask

if TYPE_CHECKING:
    from pzc.ir import IRModel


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
        from pzc.solvers import dp_circuit  # here: listing the back ends (`pzc --help`) stays light

        if dp_circuit.accepts(task):
            check_solver(options, dp_circuit.SOLVER_NAME)
            return dp_circuit.solve_circuit(task, options)
        raise BackendRefused(f"the enumerate back end cannot minimise {task.objective.value!r} on "
                             f"task {task.name!r}: `minimize error` needs a circuit with fixed levels")

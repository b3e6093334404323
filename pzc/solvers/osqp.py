"""The registered back end "osqp": the relaxed penalty method of thesis 2.3.1 on OSQP
(:mod:`pzc.solvers.penalty`, one method over any switched task), and for ``minimize
error`` (a quadratic objective) the exact branch and bound over OSQP relaxations
(:mod:`pzc.solvers.osqp_bnb`).

The penalty method is a heuristic: FEASIBLE at best, checked on the task's own maps,
never a proof. The optimality gap against an exact solver (``info["reference"]``,
``info["gap"]``, ``info["reference_s"]``) is not this back end's business: no back end
runs another one; :func:`pzc.certify.reference_gap` computes it above the solvers
(``--no-reference`` switches it off).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Optional

from pzc.ir import Solution
from pzc.solvers.base import BackendRefused, SolveOptions, modules_available
from pzc.solvers.penalty import METHODS, NO_ROUNDING, PenaltySettings, solve_penalty

if TYPE_CHECKING:
    from pzc.ir import IRModel
    from pzc.task.switched import SwitchedTask

__all__ = ["METHODS", "NO_ROUNDING", "OsqpBackend"]


class OsqpBackend:
    name = "osqp"
    description = "relaxed penalty method (thesis 2.3.1) on OSQP, rounded: a heuristic"
    capabilities = frozenset({"integer", "quadratic", "relaxation", "task", "heuristic",
                              "exact-quadratic"})
    requires = ("osqp",)
    default_solver = "improved"

    def __init__(self, **settings):
        """``settings``: the fields of :class:`~pzc.solvers.penalty.PenaltySettings`
        (weights w1, w2_start, w2_end, w2_factor; budgets max_inner, enum_coords,
        max_flip_rounds, eps, max_iter; improved_w1, flow_samples)."""
        self.settings = PenaltySettings(**settings)

    def available(self) -> bool:
        return modules_available(self.requires)

    def relaxation_transitions(self, task) -> Optional[str]:
        """The transitions formulation the caller should lower with for this back end
        (None: the compiled one will do): edge flow when the exact branch and bound of
        ``minimize error`` relaxes it much tighter (:func:`~pzc.solvers.osqp_bnb.edge_flow_pays`)."""
        from pzc.solvers.osqp_bnb import edge_flow_pays

        return "edgeflow" if task.objective == "error" and edge_flow_pays(task) else None

    def solve(self, ir: Optional["IRModel"], task: "SwitchedTask", options: SolveOptions) -> Solution:
        if task.objective == "error":  # quadratic: the exact branch and bound
            from pzc.solvers.osqp_bnb import solve_error_task

            return solve_error_task(ir, task, options)
        method = options.solver or self.default_solver
        if method not in METHODS:
            raise BackendRefused(f"the osqp back end has the methods {', '.join(map(repr, METHODS))}; "
                                 f"got {method!r}")
        return solve_penalty(task, ir, method, self.settings, options)

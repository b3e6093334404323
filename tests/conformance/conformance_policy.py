"""What the conformance suite expects of a back end, decided by its declared capabilities.

Nothing here names a back end: the suite runs every entry of ``pzc.solvers.REGISTRY``,
and a back end's ``capabilities`` (``pzc.solvers.base.CAPABILITIES``) choose its cases
and its tolerances:

* ``task`` absent: it solves a bare IR model, so it runs the hand-solved IR models; with
  ``task`` it needs the task's structure and is exercised through tasks only.
* ``quadratic``: it also gets the quadratic models and the ``minimize error`` tasks.
* ``exact``: it must answer ``optimal`` at the optimum (to :data:`EXACT`) on a feasible
  case and ``infeasible`` on an infeasible one.
* without ``exact`` (a heuristic, e.g. ``relaxation``): any answer it gives must be
  legal, verified inside the final box and never better than the optimum; it must never
  claim ``infeasible`` of a feasible case.

Whatever its capabilities, a back end that claims ``optimal`` must be at the optimum.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from pzc.solvers import REGISTRY, SolveOptions, get_backend
from pzc.solvers.base import CAPABILITIES
from pzc.ir import Status

#: every registered back end, in registry order
BACKENDS = tuple(REGISTRY)

#: no second opinion inside a back end: the suite compares against its own brute force
#: (``reference``: the osqp heuristic's exact gap solve; ``certify``: the DP certificate)
OPTIONS = SolveOptions(reference=False, certify=False)


@dataclass(frozen=True)
class Tolerance:
    """|value - expected| <= rtol·|expected| + atol·scale, ``scale`` being the case's unit
    (1 for the IR models, one charging's energy for energy tasks, ...)."""

    rtol: float
    atol: float

    def allowance(self, expected: float, scale: float) -> float:
        return self.rtol * abs(expected) + self.atol * scale

    def close(self, value: float, expected: float, scale: float = 1.0) -> bool:
        return abs(value - expected) <= self.allowance(expected, scale)


#: an exact back end's optimum: 1e-9 relative (the MILP gap pzc asks for) plus a floor of
#: 1e-12 of the case's unit for optima at zero
EXACT = Tolerance(rtol=1e-9, atol=1e-12)
#: a MILP's dual bound against its optimum: the gaps pzc asks HiGHS for
GAP = Tolerance(rtol=OPTIONS.mip_rel_gap, atol=OPTIONS.mip_abs_gap)
#: a MILP's own objective against the recount of its answer: binaries are integral only
#: to HiGHS's integrality tolerance (1e-6), and the objective carries that error
REPORTED = Tolerance(rtol=1e-6, atol=1e-9)
#: IR variable values: primal feasibility tolerance of the solvers
PRIMAL = Tolerance(rtol=1e-6, atol=1e-6)
#: how far outside its final box a re-simulated answer may end, as a fraction of the
#: line's tolerance: the same slack as pzc's own verification
#: (pzc.check.BOX_SLACK)
BOX_SLACK = 1e-6


@lru_cache(maxsize=None)
def capabilities(backend: str) -> frozenset:
    caps = get_backend(backend).capabilities
    unknown = set(caps) - set(CAPABILITIES)
    assert not unknown, f"{backend} declares unknown capabilities {sorted(unknown)}"
    return frozenset(caps)


def is_exact(backend: str) -> bool:
    return "exact" in capabilities(backend)


def takes_ir(backend: str) -> bool:
    return "task" not in capabilities(backend)


def backends_with(*required: str, ir: bool = False) -> list[str]:
    """Registered back ends declaring every capability in ``required`` (and, with
    ``ir=True``, able to solve a bare IR model)."""
    return [b for b in BACKENDS
            if set(required) <= capabilities(b) and (takes_ir(b) or not ir)]


def solve(backend: str, ir, task):
    """Run ``backend``; never skip silently when it is not installed."""
    be = get_backend(backend)
    assert be.available(), f"registered back end {backend} is not available"
    return be.solve(ir, task, OPTIONS)


# ------------------------------------------------------------------ expectations
def check_status(backend: str, status: Status, feasible: bool) -> None:
    """The status a back end may give on a case that is (in)feasible."""
    if not feasible:
        assert status not in (Status.OPTIMAL, Status.FEASIBLE), \
            f"{backend} answered {status.value} on an infeasible case"
        if is_exact(backend):
            assert status == Status.INFEASIBLE, f"exact {backend} gave {status.value}, not infeasible"
        return
    assert status != Status.INFEASIBLE, f"{backend} called a feasible case infeasible"
    if is_exact(backend):
        assert status == Status.OPTIMAL, f"exact {backend} gave {status.value} on a feasible case"


def check_value(backend: str, status: Status, value: float, optimum: float, scale: float,
                maximize: bool = False) -> None:
    """``value`` is the independent recount of the answer; ``optimum`` the proven best."""
    slack = EXACT.allowance(optimum, scale)
    worse_by = (optimum - value) if maximize else (value - optimum)
    assert worse_by >= -slack, f"{backend}: {value!r} beats the optimum {optimum!r}"
    if status == Status.OPTIMAL:
        assert worse_by <= slack, f"{backend} claims optimal at {value!r}, the optimum is {optimum!r}"

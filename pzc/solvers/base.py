"""The back-end protocol: a back end translates the IR into its own model and solves it.

Back ends import their solver lazily (inside ``solve``), so ``import pzc`` never imports
Pyomo or cvxpy; ``available()`` uses importlib to check without importing.
"""
from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional, Protocol

from pzc.ir import IRModel, Solution, Start, Status

if TYPE_CHECKING:  # structured back ends (enumerate) also look at the discrete task
    from pzc.task.switched import SwitchedTask


@dataclass(frozen=True)
class SolveOptions:
    solver: Optional[str] = None  # None: the back end's default (HiGHS)
    time_limit: Optional[float] = None  # seconds
    mip_rel_gap: float = 1e-9  # costs differ by 1e-5 relative (hold vs charge): stay exact
    mip_abs_gap: float = 1e-10  # in scaled objective units (objective scaled to ~1)
    verbose: bool = False
    threads: Optional[int] = None
    # extra HiGHS options (name, value), passed by every back end that runs HiGHS; e.g.
    # ("objective_target", v) stops the search at a value an exact solver certified
    highs_options: tuple = ()
    # mode circuits: run the exact DP first as a certificate of the MILP's answer
    certify: bool = True
    node_limit: Optional[int] = None  # branch and bound nodes (osqp B&B); None: the default
    # osqp penalty method: also solve the task exactly, for the optimality gap (info["gap"],
    # its time info["reference_s"]); False skips that solve (`pzc compile --no-reference`)
    reference: bool = True
    # a starting solution: the pipeline looks for one (pzc.solvers.start) for back ends
    # declaring "start" unless warm_start is False, and hands it over as ``start`` (every
    # IR column, checked against every row); it never changes an optimum
    warm_start: bool = True
    start: Optional[Start] = None


#: what a back end may declare in ``Backend.capabilities``
CAPABILITIES = {
    "integer": "binary and general integer variables",
    "quadratic": "a convex quadratic objective (`minimize error`, eq 2.9 with weights)",
    "exact": "proves its answers: `optimal` and `infeasible` are certificates, never a guess",
    "relaxation": "solves continuous relaxations and rounds them: answers are `feasible` at best",
    "task": "works on the task's structure (levels, modes, automaton), not on the IR alone",
    # added for pzc.pipeline, which routes by capability and never by name: a heuristic's
    # answer is its own (checked, `feasible` at best), no certificate replaces it
    "heuristic": "answers for itself by a heuristic on the task (it reports its own gap); "
                 "no exact certificate replaces its answer",
    # osqp: a heuristic on linear objectives, but `minimize error` goes to its exact branch
    # and bound over the IR, which sees every row (a robust design's scenario rows too)
    "exact-quadratic": "proves `minimize error` (a mixed-integer QP) over the IR, with every "
                       "row of the lowered model, even where its linear answers are heuristic",
    "start": "takes a starting solution of the IR (SolveOptions.start) and reports in "
             "info['warm_start'] whether its solver loaded it",
}


class Backend(Protocol):
    name: str
    description: str
    #: a subset of CAPABILITIES; tests/conformance picks each back end's cases and
    #: tolerances from it, so a new back end is tested by declaring them truthfully
    capabilities: frozenset
    requires: tuple  # importable modules needed
    default_solver: str

    def available(self) -> bool: ...

    def solve(self, ir: IRModel, task: "SwitchedTask", options: SolveOptions) -> Solution: ...


def modules_available(modules: tuple) -> bool:
    return all(importlib.util.find_spec(m) is not None for m in modules)


def limit_outcome(has_solution: bool, timed_out: bool, message: str) -> tuple[Status, str]:
    """(status, message) when a limit stopped a solver. With a solution in hand: FEASIBLE,
    a candidate that pzc.report calls ``feasible`` only after the independent simulation
    verified it. Without one: TIME_LIMIT (the time limit) or UNKNOWN (any other limit),
    never a solution status, so no objective or sequence is reported."""
    if has_solution:
        return Status.FEASIBLE, message
    return (Status.TIME_LIMIT if timed_out else Status.UNKNOWN,
            f"{message} before a feasible solution was found")


def start_report(loaded: bool, note: str = "") -> dict:
    """A back end's ``info["warm_start"]``: did its solver take SolveOptions.start?"""
    return {"loaded": bool(loaded), **({"note": note} if note else {})}


class BackendUnavailable(RuntimeError):
    """The back end's modules or its solver are not installed."""


class BackendRefused(RuntimeError):
    """The back end cannot handle this task (e.g. enumeration too large); message says why."""

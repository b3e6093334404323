"""What a back end returns: one status enum for every solver, values of the IR's variables."""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Optional

import numpy as np


class Status(str, Enum):
    """What a solve ended with. A back end's FEASIBLE is a candidate: the Result calls it
    ``feasible`` only once the independent simulation has verified the sequence, and
    otherwise ``time-limit`` / ``unknown`` (pzc.report)."""

    OPTIMAL = "optimal"  # proved optimal
    FEASIBLE = "feasible"  # a solution, optimality not proven (limit reached, heuristic)
    INFEASIBLE = "infeasible"  # proved infeasible
    TIME_LIMIT = "time-limit"  # the time limit stopped the solver without a verified solution
    UNKNOWN = "unknown"  # another limit, or an end without proof or verified solution
    ERROR = "error"  # solver failure, unbounded model, or two exact answers that disagree

    @property
    def has_solution(self) -> bool:
        return self in (Status.OPTIMAL, Status.FEASIBLE)


@dataclass
class Solution:
    status: Status
    x: Optional[np.ndarray] = None  # values of the IR variables (scaled as a back end
    # returns them, physical after Lowered.invert); None from structured solvers
    # (enumerate), which return ``levels`` instead
    objective: Optional[float] = None  # in the units of the model that was solved
    # (physical after Lowered.invert)
    solver: str = ""
    bound: Optional[float] = None  # dual bound, when the solver reports one
    nodes: Optional[int] = None
    message: str = ""
    solve_s: float = 0.0
    build_s: float = 0.0  # time to translate the IR into the back end's model
    levels: Optional[np.ndarray] = None  # level (mode) index per step: from structured
    # solvers, or decoded from x by the lowering chain's inverse (pzc.lower.chain)
    state: Optional[np.ndarray] = None  # circuit state c(0..N-1) (rows) as the MILP computed
    # it, decoded by the chain's inverse on circuits with a continuous state
    info: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Start:
    """A starting solution for a back end: a value for every column of the IR it solves
    (scaled, as the back end sees them), checked against every row and bound of that IR
    before it is handed over (:func:`pzc.lower.encode.encode_start`)."""

    x: np.ndarray
    source: str  # what found the mode sequence ("pulse-search", "exact DP", ...)
    objective: float  # of x in the IR's (scaled) units
    objective_physical: Optional[float] = None  # the same, in the task's units

    def report(self, accepted: bool, **extra) -> dict:
        """The ``warm_start`` entry of a Solution's info."""
        out = {"source": self.source, "objective": self.objective_physical, "accepted": accepted}
        out.update(extra)
        return out

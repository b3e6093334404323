"""Bridge to :mod:`pzc.check` for callers that still hold a ``DiscreteTask`` (the level
report, the Case-1 OSQP heuristic, the receding loop and the LQR study); goes with
DiscreteTask."""
from __future__ import annotations

import numpy as np

from pzc.check import (BOX_SLACK, STIFF_STEPS, Check, SequenceCost, check,  # noqa: F401  # bridge: goes with DiscreteTask
                       constant_runs, integrate, recursion)
from pzc.check import objective_value as _objective_value
from pzc.check import sequence_cost as _sequence_cost
from pzc.task.from_levels import from_discrete
from pzc.task.plant import DiscreteTask


def sequence_cost(task: DiscreteTask, levels: np.ndarray) -> SequenceCost:
    return _sequence_cost(from_discrete(task), levels)  # bridge: goes with DiscreteTask


def check_sequence(task: DiscreteTask, levels: np.ndarray) -> Check:
    return check(from_discrete(task), levels)  # bridge: goes with DiscreteTask


def objective_value(task: DiscreteTask, cost: SequenceCost, check: Check | None) -> float | None:
    """The level report's objective (``cost`` is the check's own recount)."""
    return None if check is None else _objective_value(task, check)  # bridge: goes with DiscreteTask

"""Adapter for pzc/api.py and pzc/report.py, which still hold a ``DiscreteTask``: the
check of :mod:`pzc.check` on its switched task (goes with DiscreteTask; every other
caller uses pzc.check)."""
from __future__ import annotations

import numpy as np

from pzc.check import Check, SequenceCost, check
from pzc.check import objective_value as _objective_value
from pzc.check import sequence_cost as _sequence_cost
from pzc.task.from_levels import from_discrete


def sequence_cost(task, levels: np.ndarray) -> SequenceCost:
    return _sequence_cost(from_discrete(task), levels)  # bridge: goes with DiscreteTask


def check_sequence(task, levels: np.ndarray) -> Check:
    return check(from_discrete(task), levels)  # bridge: goes with DiscreteTask


def objective_value(task, cost: SequenceCost, check: Check | None) -> float | None:
    """The level report's objective (``cost`` is the check's own recount)."""
    return None if check is None else _objective_value(from_discrete(task), check)  # bridge: goes with DiscreteTask

"""Adapter for pzc/api.py, which still lowers a ``DiscreteTask`` (goes with it; every
other caller calls :func:`pzc.lower.lower` on the switched task)."""
from __future__ import annotations

from dataclasses import replace

from pzc.lower.chain import Lowered
from pzc.lower.driver import lower as lower_switched
from pzc.lower.options import LoweringOptions
from pzc.task.from_levels import from_discrete


def lower(task, options: LoweringOptions = LoweringOptions()) -> Lowered:
    """The one chain on ``from_discrete(task)``; the result's ``task`` stays api.py's."""
    return replace(lower_switched(from_discrete(task), options), task=task)  # bridge: goes with DiscreteTask

"""Bridges from the older entry points to :mod:`pzc.lower.driver` while callers still
hand over a ``DiscreteTask`` (the lead deletes this module with DiscreteTask)."""
from __future__ import annotations

from dataclasses import replace

from pzc.lower.chain import Lowered, Reduction
from pzc.lower.driver import default_chain
from pzc.lower.driver import lower as lower_switched
from pzc.lower.options import LoweringOptions  # noqa: F401  # bridge: goes with DiscreteTask
from pzc.task.from_levels import from_discrete
from pzc.task.plant import DiscreteTask


def lower(task: DiscreteTask, options: LoweringOptions = LoweringOptions()) -> Lowered:
    """The one chain on ``from_discrete(task)``; the result's ``task`` stays the DiscreteTask
    its callers read."""
    return replace(lower_switched(from_discrete(task), options), task=task)  # bridge: goes with DiscreteTask


class _Switched(Reduction):
    """Bridge (goes with DiscreteTask): the chain's passes read a SwitchedTask."""

    name = "bridge-to-switched-task"

    def apply(self, lowered: Lowered):
        return replace(lowered, task=from_discrete(lowered.task)), lowered.task


class _Discrete(Reduction):
    """Bridge (goes with DiscreteTask): passes appended by the caller read its DiscreteTask."""

    name = "bridge-to-discrete-task"

    def __init__(self, task: DiscreteTask):
        self.task = task

    def apply(self, lowered: Lowered):
        return replace(lowered, task=self.task), None


def pass_chain(task: DiscreteTask, options: LoweringOptions = LoweringOptions()) -> list:
    """The one chain for ``task``, entered and left with the DiscreteTask (a caller that
    appends its own passes, pzc.analysis.diagnose, still reads it)."""
    return [_Switched(), *default_chain(from_discrete(task), options), _Discrete(task)]  # bridge: goes with DiscreteTask

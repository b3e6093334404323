"""Bridge from the older circuit entry point to :mod:`pzc.lower.driver` (the lead
deletes this module when every caller calls ``pzc.lower.lower``)."""
from __future__ import annotations

from pzc.lower.chain import Lowered
from pzc.lower.driver import lower
from pzc.lower.options import LoweringOptions
from pzc.task.switched import SwitchedTask


def lower_modes(task: SwitchedTask, options: LoweringOptions = LoweringOptions()) -> Lowered:
    return lower(task, options)  # bridge: goes when every caller calls pzc.lower.lower

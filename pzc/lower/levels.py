"""Semantic task -> DiscreteTask -> IR through an explicit, ordered pass chain.

The chain is a :class:`pzc.lower.chain.Chain` of reductions; the :class:`Lowered` that
:func:`lower` returns inverts a back end's solution (``lowered.invert(solution)``): the
scaling undone, the level sequence decoded from z[k, l]."""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from pzc.lower.chain import Chain, Lowered, Pass
from pzc.lower.passes.charge_limit import ChargeLimit
from pzc.lower.passes.dynamics import CondensedDynamics, SparseDynamics
from pzc.lower.passes.final_box import FinalBox
from pzc.lower.passes.initial_state import InitialState
from pzc.lower.passes.level_indicators import LevelIndicators
from pzc.lower.passes.objective import EnergyObjective, ErrorObjective, SwitchesObjective
from pzc.lower.passes.scaling import ScaleModel
from pzc.lower.passes.scenario_box import ScenarioFinalBox
from pzc.lower.passes.transitions_edgeflow import EdgeFlow
from pzc.lower.passes.transitions_pairwise import PairwiseExclusion, TransitionIndicators
from pzc.task.plant import DiscreteTask
from pzc.ir import IRModel

TRANSITIONS = ("edgeflow", "pairwise")
DYNAMICS = ("condensed", "sparse")


@dataclass(frozen=True)
class LoweringOptions:
    """Formulation choices. Defaults were picked by measurement (docs/performance.md,
    `benchmarks/formulations.py`): on the thesis 5.2 study pairwise exclusion and
    condensed dynamics solved fastest (same LP bound as edge flow on two-level circuits)."""

    transitions: Optional[str] = None  # None: the measured default (pairwise for both kinds)
    dynamics: str = "condensed"
    scale: bool = True
    products: str = "hull"  # mode circuits: "hull", "bigm" (derived M) or "naive" (M = Vmax)

    def resolved(self, modes: bool) -> "LoweringOptions":
        if modes:  # pzc.lower.modes.ModeLoweringOptions holds the measured default
            from pzc.lower.modes import ModeLoweringOptions

            return replace(self, transitions=self.transitions or ModeLoweringOptions().transitions)
        return replace(self, transitions=self.transitions or "pairwise")


def pass_chain(task: DiscreteTask, options: LoweringOptions) -> list[Pass]:
    options = options.resolved(modes=False)
    chain: list[Pass] = [LevelIndicators()]
    if options.transitions == "pairwise":
        chain += [PairwiseExclusion(), TransitionIndicators()]
    else:
        chain += [EdgeFlow()]
    chain += [SparseDynamics() if options.dynamics == "sparse" else CondensedDynamics(),
              InitialState(), FinalBox()]
    if task.scenarios:  # robust design (thesis eq 2.14), pzc.analysis.robust
        chain += [ScenarioFinalBox()]
    objectives = {"energy": EnergyObjective, "switches": SwitchesObjective, "error": ErrorObjective}
    chain += [objectives[task.objective]()]
    chain += [ChargeLimit()]
    if options.scale:
        chain += [ScaleModel()]
    return chain


def lower(task: DiscreteTask, options: LoweringOptions = LoweringOptions()) -> Lowered:
    """Run the pass chain; the result's ``ir`` is what back ends receive, and its
    ``invert`` maps their solutions back to the task."""
    options = options.resolved(modes=False)
    if options.transitions not in TRANSITIONS or options.dynamics not in DYNAMICS:
        raise ValueError(f"unknown formulation {options}")
    return Chain(pass_chain(task, options)).lower(Lowered(task, IRModel(name=task.name)))

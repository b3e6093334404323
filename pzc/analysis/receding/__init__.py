"""Receding horizon (thesis 2.5.3, 3.3.5): one loop over any switched task.

``loop`` (the loop, its results and the step-solver choice by capability),
``resolve_ir`` (row shifts of one compiled MILP), ``resolve_dp`` (the exact DP on the
re-targeted task), ``rebuild`` (the text-rebuilding reference), ``report`` (text, plot,
`pzc simulate` arguments).
"""
from pzc.analysis.receding.loop import (Disturbance, Loop, Mechanics, RecedingInfeasible,
                                        RecedingResult, StepSolve, mechanics, run_receding,
                                        step_solver, task_notes)

__all__ = ["Disturbance", "Loop", "Mechanics", "RecedingInfeasible", "RecedingResult",
           "StepSolve", "mechanics", "run_receding", "step_solver", "task_notes"]

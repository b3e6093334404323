"""The naive Case-2 receding horizon: rebuild the remaining problem from text.

The reference of :mod:`pzc.analysis.receding_modes` (same decisions, checked by the
tests) and its baseline in ``benchmarks/receding_reuse.py``: at step k the task's text
gets ``steps N-k``, ``start`` at the measured mechanical signals *and* the node
voltages c(k-1), ``limit charges`` less the closings used, and the circuit's
``initial`` mode set to the mode applied last (:func:`pzc.analysis.receding_text.
remaining_source`); then it is parsed, checked, discretised and turned into a
ModeTask like any spec, and solved by the same exact DP.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from pzc.analysis.receding_modes import ModeStepSolver
from pzc.analysis.receding_text import remaining_source
from pzc.task.switched import ModeTask


class ModeTextStepSolver(ModeStepSolver):
    """:class:`ModeStepSolver` whose remaining problem comes from edited text."""

    def __init__(self, compiled, options=None):
        from pzc.solvers.base import SolveOptions

        super().__init__(compiled, options or SolveOptions())
        self.compiled = compiled
        S = self.mech.S
        if S.shape[0] != S.shape[1] or len(self.task.loads) != 1:
            raise ValueError("rebuilding from text needs one actuator whose signals "
                             "determine its state")

    def remaining(self, past: Sequence[int], c_prev: np.ndarray, x_meas: np.ndarray) -> ModeTask:
        import pzc.pipeline as api

        task, spec = self.task, self.compiled.spec
        k = len(past)
        mode = task.mode_names[int(past[-1])] if k else task.initial_mode
        left = None
        if task.charge_limit is not None:
            left = task.charge_limit - (task.sequence_cost(past)["charges"] if k else 0)
        names = self.mech.signal_names + task.node_names
        units = self.mech.signal_units + ("V",) * task.n_nodes
        values = np.concatenate([self.mech.S @ x_meas, c_prev if k else task.c0])
        text = remaining_source(spec.source, spec.file, task.name, task.circuit, task.steps - k,
                                {n: float(v) for n, v in zip(names, values)},
                                dict(zip(names, units)), mode, left)
        return api.build(api.loads(text, spec.file), task.name, self.compiled.options).discrete

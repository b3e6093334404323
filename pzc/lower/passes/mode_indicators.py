"""Pass ``mode-indicators`` (``level-indicators`` on finite-state tasks): one binary per
(step, mode), exactly one mode per step.

Accepts: a SwitchedTask and an empty IR; on circuits Layout.bounds (ModeBounds).
Produces: binaries w[k, m] (k = 0..N-1) with sum_m w[k, m] = 1 (eq 3.18); the IR
          declares them its one-hot decision columns (``Structure.one_hot``). On a
          finite-state task mode l is level l (block z, rows one_level) and the plant
          input is u(k) = sum_l V_l z[k, l].
Tightens: w[k, m] is fixed to 0 when mode m cannot be active at step k
          (:func:`reachable_modes`): the layers of the mode graph from the initial mode,
          pruned by the guards.
Inverse: the mode index per step, argmax_m w[k, m] (unless the solver gave it).
"""
from __future__ import annotations

import numpy as np

from pzc.ir import VarKind
from pzc.lower.chain import BothKinds, Lowered, decode_sequence
from pzc.lower.rows import selector

#: (variable block, row block, variable note, row note) per kind: finite-state first
BLOCKS = {True: ("z", "one_level", "z[k,l] = 1 when the circuit is at level l in step k",
                 "sum_l z[k,l] = 1"),
          False: ("w", "one_mode", "w[k,m] = 1 when mode m is active in step k",
                  "sum_m w[k,m] = 1 (eq 3.18)")}


def reachable_modes(lowered: Lowered) -> tuple[frozenset, ...]:
    """The modes that can be active at each step k = 0..N-1.

    Circuits: the layers of :func:`pzc.task.bounds.mode_bounds` (guards checked on the
    interval boxes). Finite-state tasks: the same layers computed exactly, since the
    state before step k >= 1 is b of the previous mode (c0 before step 0); with a hold
    on every level this is "at most k + 1 switch actions from the initial level"."""
    bounds = lowered.layout.bounds
    if bounds is not None:
        return tuple(bounds.reachable)
    task = lowered.task
    succ, values = task.successors(), task.mode_values()
    guarded = [bool(m.G.size) for m in task.modes]

    def after(layer):
        return frozenset(b for a, c in layer for b in succ[a] if not guarded[b] or task.modes[b].allows(c))

    out = [after([(task.mode_index(task.initial_mode), task.c0.astype(float))])] if task.steps else []
    while len(out) < task.steps:
        nxt = after([(b, values[b]) for b in sorted(out[-1])])
        if nxt == out[-1]:  # from step 1 on a layer depends on the layer before only
            out += [nxt] * (task.steps - len(out))
        else:
            out.append(nxt)
    return tuple(out)


class ModeIndicators(BothKinds):
    names = ("level-indicators", "mode-indicators")

    def __init__(self, finite_state: bool):
        super().__init__(finite_state)
        self.requires = () if finite_state else ("bounds",)

    def refusal(self, lowered: Lowered) -> str:
        if lowered.layout.indicators is not None:
            return "the model has indicators already"
        return super().refusal(lowered)

    def apply(self, lowered: Lowered):
        task = lowered.task
        N, M = task.steps, len(task.modes)
        ub = np.zeros((N, M))
        for k, reach in enumerate(reachable_modes(lowered)):
            ub[k, list(reach)] = 1.0
        var, rows_name, var_note, row_note = BLOCKS[self.finite_state]
        ir, w = lowered.ir.add_vars(var, (N, M), VarKind.BINARY, 0.0, ub.ravel(), self.name,
                                    note=var_note)
        one_hot = selector(ir.n_vars, np.repeat(np.arange(N), M), w.start + np.arange(N * M),
                           np.ones(N * M))
        ir, _ = ir.add_rows(rows_name, one_hot, 1.0, 1.0, self.name, (N,), note=row_note)
        ir = ir.with_structure(one_hot=w)
        return lowered.with_(ir.mark_pass(self.name), indicators=w), w

    def invert(self, solution, w):
        return decode_sequence(solution, w)

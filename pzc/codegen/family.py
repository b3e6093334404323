"""The task family of ``pzc codegen``: the task plus the box of states its law must handle.

The state x the on-board law reads (``pzc_state_names`` in pzc_law.h) is every actuator's
plant state followed by the circuit's node voltages, in SI units. A ``family`` block of
the task bounds each of them at the first decision (``family { theta -0.02 .. 0.02 rad;
omega -20 .. 20 rad/s }``); the receding law of a level circuit serves the later decisions
over the tube of its own closed loop from there (pzc.codegen.law), widened per step by the
family's ``margin`` items (``margin offset 0.1 V`` or ``margin theta 1e-5 rad, omega 0.01
rad/s``: how far a disturbance may move the state in one step); a family without a
``margin`` line is served over its own box at every step (``StateBox.margin`` None). On a circuit with fixed levels (thesis
Case 1) the one node is the actuator voltage u, which says which level was applied last
(mode l leaves c = b_l, eq 3.16 with A = 0): the law reads the previous level from it, so
the family gives it no range and the box covers every level.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError
from pzc.semantic import model
from pzc.task.from_levels import is_level_task
from pzc.task.switched import SwitchedTask


@dataclass(frozen=True)
class StateBox:
    """lo <= x <= hi for the law's state x: the plant states of every actuator (in task
    load order), then the circuit nodes. ``plant`` is how many of the entries are plant
    states; on a level task the last entry (the actuator voltage) is the previous level."""

    names: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray
    plant: int
    levels: bool
    #: per entry, how far a disturbance may move it in one step (SI; the family's
    #: ``margin``): each later decision step's box is widened by it (pzc.codegen.law.next_box)
    margin: Optional[np.ndarray] = None

    @property
    def step_margin(self) -> np.ndarray:
        return np.zeros(self.size) if self.margin is None else self.margin

    def with_plant_range(self, lo: np.ndarray, hi: np.ndarray) -> "StateBox":
        """The same box with the plant states in [lo, hi] (the other entries unchanged)."""
        new_lo, new_hi = self.lo.copy(), self.hi.copy()
        new_lo[:self.plant], new_hi[:self.plant] = lo, hi
        return replace(self, lo=new_lo, hi=new_hi)

    @property
    def size(self) -> int:
        return len(self.names)

    def corners(self, dims: int | None = None) -> np.ndarray:
        """(2^d, nx): every corner of the box over its first ``dims`` entries (default the
        plant states on a level task, every entry otherwise; the others at their midpoints)."""
        d = (self.plant if self.levels else self.size) if dims is None else dims
        bits = (np.arange(2 ** d)[:, None] >> np.arange(d)[None, :]) & 1
        out = np.tile((self.lo + self.hi) / 2, (2 ** d, 1))
        out[:, :d] = np.where(bits, self.hi[:d], self.lo[:d])
        return out

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """(count, nx) points drawn uniformly over the box (on a level task over the plant
        states, the level node at its midpoint: the caller picks the levels)."""
        d = self.plant if self.levels else self.size
        out = np.tile((self.lo + self.hi) / 2, (count, 1))
        out[:, :d] = rng.uniform(self.lo[:d], self.hi[:d], (count, d))
        return out


def _refuse(message: str, span, expected: str, help: str = "") -> PzcError:
    return PzcError(Diagnostic(Code.UNSUPPORTED, message, span, expected=expected, help=help))


def state_box(t: model.Task, task: SwitchedTask) -> StateBox:
    """The box of the law's state from the task's ``family`` block; refuses (E-unsupported,
    at the task) what the law cannot take: no family, robust scenario loads, a plant whose
    signals do not name its state (a transfer function with zeros)."""
    if t.family is None:
        raise _refuse(f"task '{t.name}' has no `family` block", t.span,
                      "a `family { SIGNAL LO .. HI; ... }` block bounding every state",
                      "e.g. `family { theta -0.02 .. 0.02 rad; omega -20 .. 20 rad/s }`")
    if task.scenarios:
        raise _refuse(f"task '{t.name}' is robust: the on-board law is built for one plant", t.span,
                      "a task without `robust`")
    bound = {(b.owner, b.signal): (b.lo, b.hi) for b in t.family.bounds}
    names, lo, hi = [], [], []
    for ld in task.actuators:
        S = ld.plant.S
        if S.shape[0] != S.shape[1] or not np.allclose(S, np.eye(S.shape[0])):
            raise _refuse(f"the signals of actuator '{ld.name}' are not its state", t.span,
                          "an actuator given by physical parameters, matrices or a transfer "
                          "function without zeros")
        for name in ld.plant.signal_names:
            a, b = bound[(ld.name, name)]
            names.append(f"{ld.name}.{name}")
            lo.append(a)
            hi.append(b)
    plant = len(names)
    levels = is_level_task(task)
    for i, node in enumerate(task.node_names):
        names.append(f"{task.circuit}.{node}")
        if levels:
            volts = [float(m.b[0]) for m in task.modes]
            lo.append(min(volts))
            hi.append(max(volts))
        else:
            a, b = bound[("circuit", node)]
            lo.append(a)
            hi.append(b)
    declared = t.family is not None and bool(t.family.margins)  # no margin: the box at every step
    return StateBox(tuple(names), np.array(lo, float), np.array(hi, float), plant, levels,
                    step_margins(t, task, len(names)) if declared else None)


def step_margins(t: model.Task, task: SwitchedTask, size: int) -> np.ndarray:
    """Per entry of the law's state, how far a disturbance may move it in one step: the
    family's ``margin SIG QTY`` items, plus |B| d for ``margin offset d`` (an input offset
    d enters the plant as B d, eq 3.1), 0 for the circuit nodes."""
    out = np.zeros(size)
    margins = t.family.margins if t.family is not None else ()
    at = 0
    for ld in task.actuators:
        for i, name in enumerate(ld.plant.signal_names):
            out[at + i] = sum(m.value for m in margins if m.signal == name and m.owner == ld.name)
        offset = sum(m.value for m in margins if m.signal == "offset")
        out[at:at + ld.plant.order] += np.abs(np.asarray(ld.plant.B, float).reshape(-1)) * offset
        at += ld.plant.order
    return out


def at_state(task: SwitchedTask, box: StateBox, x: np.ndarray, k: int, prev: int) -> SwitchedTask:
    """The remaining-horizon task at decision step k from state x after mode ``prev``: the
    same circuit, boxes and objective over N - k steps (as pzc.analysis.receding
    re-targets it), each actuator started from its part of x, the nodes from the rest of
    the box's entries, and the charge limit, if any, the charges left that x carries
    after them (pzc.codegen.charges)."""
    loads, at = [], 0
    for ld in task.loads:
        n = ld.plant.order
        loads.append(replace(ld, x0=np.asarray(x[at:at + n], float).copy()))
        at += n
    c0 = np.asarray(x[box.plant:box.size], float).copy()
    if box.levels:
        c0 = np.array(task.modes[prev].b, float)
    limit = task.charge_limit
    if limit is not None and len(x) > box.size:
        limit = int(round(float(x[box.size])))
    return replace(task, loads=tuple(loads), c0=c0, initial_mode=task.mode_names[prev],
                   steps=task.steps - k, charge_limit=limit)

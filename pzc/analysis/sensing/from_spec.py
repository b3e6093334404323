"""A checked .pzs task -> the StochasticPlant of eq 4.1.

The sampled plant (A, B per volt) comes from the compiler's discretisation; the rest
from the task's chapter-IV lines:

* C: one row per ``sensor`` line (the row of the signal map S for that signal), R: the
  squared sensor noise on the diagonal;
* Bw = B and Q = (``disturbance noise input`` SD)²: the disturbance is a voltage added
  to the input, as in thesis 4.4; ``disturbance noise SIG SD`` lines add process noise
  on those signals (more columns of Bw, more diagonal entries of Q);
* P0 from the ``start ... +- SD`` spreads (diagonal in the signals), x0 from the start
  means;
* W and x_d from the final lines and their ``weight`` lines (``minimize error``, eq
  4.17); with ``minimize energy`` (thesis 4.5) every final line weighs 1 (SI).

Only two-level on-off circuits: the integer re-solves choose u ∈ {0, u_on} per step.
"""
from __future__ import annotations

import numpy as np

from pzc.semantic import model
from pzc.task.switched import SwitchedTask

from .model import StochasticPlant


class NotSchedulable(ValueError):
    """The task cannot be a sensor-scheduling task (a message for the user)."""


def stochastic_plant(spec: model.Spec, task: model.Task, level: SwitchedTask) -> StochasticPlant:
    """The sensing model of ``task`` on its level task ``level`` (one actuator, on-off)."""
    if task.sensing is None:
        raise NotSchedulable(f"task '{task.name}' has no `sensor` line")
    u_on = _on_voltage(level)
    actuator = level.actuators[0]
    plant = actuator.plant
    S = plant.S
    if S.shape[0] != S.shape[1]:
        raise NotSchedulable("sensor scheduling needs the signals to determine the state "
                             "(a transfer function without zeros, a physical or a discrete actuator)")
    S_inv = np.linalg.inv(S)
    C = np.array([S[plant.signal_index(s.signal)] for s in task.sensing.sensors])
    R = np.diag([s.noise ** 2 for s in task.sensing.sensors])
    spread = np.zeros(plant.order)
    for sv in task.start:
        if sv.owner in ("", task.actuator):
            spread[plant.signal_index(sv.signal)] = sv.spread
    P0 = S_inv @ np.diag(spread ** 2) @ S_inv.T
    weights = np.zeros(plant.order)
    targets = np.zeros(plant.order)
    for row in actuator.final:
        weights[row.signal] = row.weight if row.weight is not None else 1.0
        targets[row.signal] = row.target
    W = S.T @ np.diag(weights) @ S
    Bw, Q = _disturbance(task, plant, S_inv)
    return StochasticPlant(A=plant.A, B=plant.B, C=C, Q=Q, Bw=Bw,
                           R=R, P0=P0, N=level.steps, x_d=S_inv @ targets, W=W, u_on=u_on,
                           x0=actuator.x0, name=task.name)


def _disturbance(task: model.Task, plant, S_inv: np.ndarray):
    """Bw and Q: the input noise through B (column 1), then per-signal process noise
    (``disturbance noise SIG SD``) through the state directions of those signals."""
    cols, var = [plant.B], [task.disturbance.input_noise ** 2]
    for sv in task.disturbance.noise:
        cols.append(S_inv[:, plant.signal_index(sv.signal)])
        var.append(sv.value ** 2)
    return np.stack(cols, axis=1), np.diag(var)


def _on_voltage(level: SwitchedTask) -> float:
    volts = sorted(set(float(v) for v in level.mode_values()[:, level.actuators[0].node]))
    if len(volts) != 2 or volts[0] != 0.0:
        raise NotSchedulable("sensor scheduling re-solves on-off inputs: the circuit needs exactly "
                             f"two levels, 0 V and the supply (it has {', '.join(f'{v:g} V' for v in volts)})")
    return volts[1]

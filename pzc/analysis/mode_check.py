"""Independent re-verification of a mode sequence on a Case-2 circuit.

The circuit state is recomputed from the mode maps in volts (not from the solver's
continuous variables, whose difference is reported), every guard and mode-graph edge
is re-checked, and each actuator's final state is obtained by integrating its
continuous model with its node voltage held over each sample (when the actuator has a
continuous model), exactly as :mod:`pzc.analysis.simulate` does for Case 1.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from pzc.analysis.simulate import BOX_SLACK, integrate, recursion
from pzc.task.switched import ModeTask


@dataclass(frozen=True)
class ModeCheck:
    circuit: np.ndarray  # (N, n_c) node voltages c(0..N-1), recomputed
    signals: list  # per load: (N+1, m) signals of the discrete recursion
    final: dict  # "signal" or "load.signal" -> value at step N (integrated)
    inside: dict  # same keys -> bool
    legal: bool
    ok: bool
    method: str
    state_deviation: Optional[float]  # max |solver c - recomputed c| in V, when known


def signal_label(task: ModeTask, j: int, name: str) -> str:
    """Signals of the first actuator keep their names; others get ``actuator.signal``."""
    return name if j == 0 else f"{task.loads[j].name}.{name}"


def check_modes(task: ModeTask, modes, solver_state: Optional[np.ndarray] = None) -> ModeCheck:
    modes = np.asarray(modes, dtype=int)
    c = task.run(modes)
    legal = task.legal(modes)
    signals, final, inside, methods = [], {}, {}, set()
    for j, load in enumerate(task.loads):
        u = c[:, load.node]
        xs = recursion(load.plant, load.x0, u)
        S = load.plant.S
        if load.plant.Ac is not None:
            x_final = integrate(load.plant, load.x0, u)
            methods.add("ODE integration of the continuous model")
        else:
            x_final = xs[-1]
            methods.add("discrete recursion of the given matrices")
        s_final = S @ x_final
        signals.append(xs @ S.T)
        names = load.plant.signal_names
        for i, name in enumerate(names):
            final[signal_label(task, j, name)] = float(s_final[i])
        for row in load.final:
            slack = BOX_SLACK * row.tolerance
            inside[signal_label(task, j, names[row.signal])] = bool(
                row.lo - slack <= s_final[row.signal] <= row.hi + slack)
    deviation = None
    if solver_state is not None and solver_state.shape == c.shape:
        deviation = float(np.max(np.abs(solver_state - c))) if c.size else 0.0
    method = " and ".join(sorted(methods)) + "; circuit re-run from the mode maps"
    return ModeCheck(c, signals, final, inside, legal, legal and all(inside.values()), method,
                     deviation)


def next_step_power(task: ModeTask, c_final: np.ndarray) -> Optional[float]:
    """Average supply power of repeating the motion (thesis 3.3.4, "remaining steps").

    The actuator (the first load's node) starts the next motion at 0 V, takes back what
    the storage holds with the best single recover mode, then is charged once from the
    supply; the energy of that charging, in the task's convention, over the horizon.
    None when the circuit has no recover or no charge mode."""
    node = task.loads[0].node
    recover = [m for m, mode in enumerate(task.modes) if mode.kind == "recover"]
    charge = [m for m, mode in enumerate(task.modes) if node in mode.supplied]
    if not recover or not charge:
        return None
    start = np.array(c_final, dtype=float)
    start[node] = 0.0
    after = [task.modes[m].apply(start) for m in recover if task.modes[m].allows(start)]
    best = max(after, key=lambda c: c[node], default=start)
    energy = min(task.charge_energy(m, best) for m in charge)
    return float(energy / task.horizon)

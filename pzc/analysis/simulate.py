"""Independent re-verification of a switching sequence, in physical units.

Nothing here reuses the IR, the condensed map or the scaling: the sequence's costs are
recounted edge by edge on the automaton, and the trajectory is recomputed by
integrating the continuous model (when there is one) with the held voltages, so an
error in discretisation, lowering, scaling or a back end shows up as a failed check.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.integrate

from pzc.task.plant import DiscretePlant, DiscreteTask

# A final value counts as inside its box when it is within this fraction of the
# tolerance outside it: solvers accept rows violated by ~1e-9 in scaled units.
BOX_SLACK = 1e-6


@dataclass(frozen=True)
class SequenceCost:
    energy_J: float
    charges: int
    switches: int
    legal: bool
    illegal_step: int = -1


@dataclass(frozen=True)
class Check:
    states: np.ndarray  # (N+1, n) from the discrete recursion
    signals: np.ndarray  # (N+1, m)
    final: dict  # signal name -> value at step N (from the independent simulation)
    inside: dict  # final signal name -> bool
    ok: bool
    method: str
    max_deviation: float  # largest |discrete - integrated| signal value at step N
    error: float | None = None  # ``minimize error``: sum w (s(N) - target)² of ``final``


def sequence_cost(task: DiscreteTask, levels: np.ndarray) -> SequenceCost:
    """Recount energy, chargings and switches of a level sequence on the automaton."""
    g, names = task.graph, task.levels
    prev = task.initial_level
    energy, charges, switches = 0.0, 0, 0
    for k, l in enumerate(levels):
        cur = names[int(l)]
        if not g.has_edge(prev, cur):
            return SequenceCost(np.nan, 0, 0, False, k)
        d = g.edges[prev, cur]
        energy += d["energy_J"] + g.nodes[cur]["hold_J"]
        charges += d["charges"]
        switches += d["switch"]
        prev = cur
    return SequenceCost(energy, charges, switches, True)


def recursion(plant: DiscretePlant, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """States x(0..N) of x(k+1) = A x(k) + B u(k)."""
    A, B = plant.A, plant.B
    xs = np.empty((len(u) + 1, A.shape[0]))
    xs[0] = x0
    for k, uk in enumerate(u):
        xs[k + 1] = A @ xs[k] + B * uk
    return xs


def constant_runs(u: np.ndarray) -> list[tuple[float, int]]:
    """(voltage, number of samples) for each run of equal consecutive inputs."""
    runs: list[tuple[float, int]] = []
    for uk in u:
        if runs and runs[-1][0] == uk:
            runs[-1] = (uk, runs[-1][1] + 1)
        else:
            runs.append((float(uk), 1))
    return runs


#: |fastest eigenvalue| x run length above which a run counts as stiff (explicit DOP853
#: would need more steps than this)
STIFF_STEPS = 1e5


def integrate(plant: DiscretePlant, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Final state by integrating dx/dt = Ac x + Bc u (DOP853), one call per run of a
    held voltage: a switching sequence has few runs, so this stays cheap for long N."""
    Ac, Bc, Ts = plant.Ac, plant.Bc, plant.Ts
    x = np.asarray(x0, dtype=float).copy()
    fastest = float(np.max(np.abs(np.linalg.eigvals(Ac)))) if Ac.size else 0.0
    for uk, length in constant_runs(u):
        span = length * Ts
        # an explicit method needs ~|lambda|*T steps: a stiff actuator (e.g. a damping pole
        # at -2e10 1/s) would take billions, so those runs go to the implicit Radau method
        stiff = fastest * span > STIFF_STEPS
        method = {"method": "Radau", "jac": Ac} if stiff else {"method": "DOP853"}
        sol = scipy.integrate.solve_ivp(lambda t, y: Ac @ y + Bc * uk, (0.0, span), x,
                                        rtol=1e-11, atol=1e-14, **method)
        x = sol.y[:, -1]
    return x


def check_sequence(task: DiscreteTask, levels: np.ndarray) -> Check:
    """Simulate the sequence and re-verify every final box."""
    u = task.voltages[np.asarray(levels, dtype=int)]
    xs = recursion(task.plant, task.x0, u)
    S = task.plant.S
    if task.plant.Ac is not None:
        x_final, method = integrate(task.plant, task.x0, u), "ODE integration of the continuous model"
    else:
        x_final, method = xs[-1], "discrete recursion of the given matrices"
    s_final = S @ x_final
    deviation = float(np.max(np.abs(s_final - S @ xs[-1]))) if len(u) else 0.0
    names = task.plant.signal_names
    final = {names[i]: float(s_final[i]) for i in range(len(names))}
    inside = {}
    for row in task.final:
        if not row.is_box:  # a target only (``minimize error``): no constraint
            inside[names[row.signal]] = True
            continue
        slack = BOX_SLACK * row.tolerance
        inside[names[row.signal]] = bool(row.lo - slack <= s_final[row.signal] <= row.hi + slack)
    error = float(task.final_error(s_final)) if task.objective == "error" else None
    return Check(xs, xs @ S.T, final, inside, all(inside.values()), method, deviation, error)


def objective_value(task: DiscreteTask, cost: SequenceCost, check: Check | None) -> float | None:
    """The task's objective in physical units from the independent recount: energy (J),
    switches, or the final error of the independent simulation (``minimize error``)."""
    if not cost.legal:
        return None
    if task.objective == "error":
        return None if check is None else check.error
    return float(cost.energy_J) if task.objective == "energy" else float(cost.switches)

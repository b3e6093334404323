"""Test helpers: level-task builders (SwitchedTask, no compiler needed) and a naive brute force.

``brute_force`` is deliberately independent of the ``enumerate`` back end: it walks
``itertools.product`` over every level sequence, checks legality edge by edge against
the graph, simulates ``x <- A x + B u`` step by step (never ``input_map``), and prices
each step from the graph's attributes with its own formula. It is exponential; use it
for N <= 12 (two levels) or N <= 10 (three levels).
"""
from __future__ import annotations

import itertools
from dataclasses import replace
from typing import Optional

import networkx as nx
import numpy as np
from scipy.signal import cont2discrete

from pzc.task.from_levels import level_mode
from pzc.task.plant import DiscretePlant, FinalRow
from pzc.task.switched import Load, SwitchedTask

# Thesis Table 2.1, simulation system
J, b, k, G = 1.4e-12, 3.4e-11, 3.2e-6, 8e-8
C, R, TS, VS = 1e-9, 3e9, 1e-4, 20.0

# Same rule as the enumerate back end documents: final values within 1e-9 relative
# of the box bounds (fallback: of the signal's scale when the bounds are 0).
REL_TOL = 1e-9


def leg_plant(Ts: float = TS) -> DiscretePlant:
    Ac = np.array([[0.0, 1.0], [-k / J, -b / J]])
    Bc = np.array([[0.0], [G / J]])
    Ad, Bd, *_ = cont2discrete((Ac, Bc, np.eye(2), np.zeros((2, 1))), Ts, method="zoh")
    return DiscretePlant(
        A=Ad, B=Bd[:, 0], Ts=Ts, S=np.eye(2), signal_names=("theta", "omega"),
        signal_units=("rad", "rad/s"), Ac=Ac, Bc=Bc[:, 0], note=f"ZOH of eq 2.1 at {Ts} s",
    )


def _graph(levels: dict[str, float], edges: list[tuple[str, str, str]], Ts: float) -> nx.DiGraph:
    g = nx.DiGraph()
    for name, v in levels.items():
        g.add_node(name, voltage=v, hold_J=v * v / R * Ts)
        g.add_edge(name, name, kind="hold", energy_J=0.0, charges=0, switch=0)
    for a, z, kind in edges:
        energy = C * VS * (levels[z] - levels[a]) if kind == "charge" else 0.0
        g.add_edge(a, z, kind=kind, energy_J=energy, charges=int(kind == "charge"), switch=1)
    return g


def onoff_graph(Ts: float = TS) -> nx.DiGraph:
    return _graph({"off": 0.0, "on": VS}, [("off", "on", "charge"), ("on", "off", "drain")], Ts)


def three_level_graph(Ts: float = TS) -> nx.DiGraph:
    """off/mid/on: off->mid, mid->on, off->on charge; on->off, mid->off drain.

    There is no on->mid edge: mid is not reachable directly from on."""
    return _graph(
        {"off": 0.0, "mid": VS / 2, "on": VS},
        [("off", "mid", "charge"), ("mid", "on", "charge"), ("off", "on", "charge"),
         ("on", "off", "drain"), ("mid", "off", "drain")],
        Ts,
    )


def recovery_graph(Ts: float = TS) -> nx.DiGraph:
    """The fixed-level charge-recovery circuit of thesis Fig 3.3 (Case 1), with the
    intermediate levels of examples/recovery_macro.pzs: on -> i1 transfers charge into
    the storage, i1 -> i2 takes it back, both free; only charges draw from the supply."""
    return _graph(
        {"off": 0.0, "i1": 7.0, "i2": 15.4, "on": VS},
        [("off", "on", "charge"), ("on", "off", "drain"), ("on", "i1", "transfer"),
         ("i1", "off", "drain"), ("i1", "on", "charge"), ("i1", "i2", "return"),
         ("i2", "on", "charge"), ("i2", "off", "drain")],
        Ts,
    )


def make_task(
    steps: int,
    final: list[tuple[int, float, float]],
    *,
    graph: Optional[nx.DiGraph] = None,
    objective: str = "energy",
    charge_limit: Optional[int] = None,
    initial_level: str = "off",
    x0=None,
    Ts: float = TS,
    name: str = "t",
) -> SwitchedTask:
    """A level task on the Table 2.1 simulation system; ``final`` = (signal, target, tol).

    The levels, sorted by voltage, are the modes (A = 0, b = V, :func:`level_mode`); the
    graph's edge energies C·Vs·Δu and holds V²/R·Ts are the whole energy (no state part)."""
    g = graph if graph is not None else onoff_graph(Ts)
    levels = tuple(sorted(g.nodes, key=lambda n: g.nodes[n]["voltage"]))
    leg = Load("leg", leg_plant(Ts), 0, np.zeros(2) if x0 is None else np.asarray(x0, float),
               tuple(FinalRow(s, t, w) for s, t, w in final), C, R)
    return SwitchedTask(
        name=name, node_names=("u",), capacitances=np.array([C]), supply=VS,
        modes=tuple(level_mode(lv, g.nodes[lv]["voltage"], g.nodes[lv]["hold_J"]) for lv in levels),
        graph=g, initial_mode=initial_level, c0=np.array([g.nodes[initial_level]["voltage"]], float),
        loads=(leg,), steps=steps, Ts=Ts, objective=objective, charge_limit=charge_limit,
        circuit="onoff",
    )


def actuator(task: SwitchedTask) -> Load:
    """The task's (only) actuator load."""
    return task.actuators[0]


def final_rows(task: SwitchedTask) -> tuple[FinalRow, ...]:
    """The actuator's final lines."""
    return actuator(task).final


def with_final(task: SwitchedTask, final) -> SwitchedTask:
    """The task with the actuator's final lines (and every scenario's) replaced."""
    rows = tuple(final)
    return replace(task, loads=tuple(replace(ld, final=rows) for ld in task.loads))


def with_scenario(task: SwitchedTask, plant: DiscretePlant, x0, label: str) -> SwitchedTask:
    """The task plus a robust scenario: a load on the actuator's node with the same final
    lines and its own plant and initial state (thesis eq 2.14)."""
    leg = actuator(task)
    scenario = replace(leg, name=f"{leg.name}#{label}", plant=plant,
                       x0=np.asarray(x0, float), scenario=label)
    return replace(task, loads=task.loads + (scenario,))


def voltages(task: SwitchedTask) -> np.ndarray:
    """(L,) the level voltages, in mode order."""
    return np.array([mode.b[0] for mode in task.modes], float)


# ---------------------------------------------------------------- independent checks

def simulate(task: SwitchedTask, seq, load: Optional[Load] = None) -> np.ndarray:
    """Final signals S x(N) of ``load`` (default: the actuator) under a level-index
    sequence, by stepping x <- A x + B u with the modes' level voltages."""
    load = actuator(task) if load is None else load
    p = load.plant
    volts = [task.modes[i].b[0] for i in seq]
    x = np.array(load.x0, dtype=float)
    for u in volts:
        x = p.A @ x + p.B * u
    return p.S @ x


def box_tolerance(task: SwitchedTask) -> np.ndarray:
    tol = []
    for r in final_rows(task):
        t = REL_TOL * max(abs(r.lo), abs(r.hi))
        tol.append(t)
    return np.array(tol)


def in_box(task: SwitchedTask, s: np.ndarray, slack: float = 1.0) -> bool:
    tol = box_tolerance(task) * slack
    return all(r.lo - t <= s[r.signal] <= r.hi + t for r, t in zip(final_rows(task), tol))


def sequence_cost(task: SwitchedTask, seq) -> tuple[float, int]:
    """(objective, external charges) of a legal sequence, from the graph attributes."""
    g, names = task.graph, task.mode_names
    prev, cost, charges = task.initial_mode, 0.0, 0
    for i in seq:
        cur = names[i]
        d = g[prev][cur]
        if task.objective == "switches":
            cost += d["switch"]
        else:
            cost += d["energy_J"] + task.modes[i].hold_J
        charges += d["charges"]
        prev = cur
    return cost, charges


def final_error(task: SwitchedTask, s: np.ndarray) -> float:
    """sum_i w_i (s_i - target_i)^2 over the weighted final lines (``minimize error``)."""
    return float(sum(r.weight * (s[r.signal] - r.target) ** 2 for r in final_rows(task)
                     if r.weight is not None))


def is_legal(task: SwitchedTask, seq) -> bool:
    prev = task.initial_mode
    for i in seq:
        cur = task.mode_names[i]
        if cur not in task.graph[prev]:
            return False
        prev = cur
    return True


def brute_force(task: SwitchedTask):
    """(best objective, best sequence) over every legal sequence, or (None, None).

    The objective is the task's: energy or switches from the graph, or for ``minimize
    error`` the weighted squared final error of the actuator's simulated signals; robust
    scenario loads must end in the box too."""
    L, N = len(task.modes), task.steps
    best, best_seq = None, None
    for seq in itertools.product(range(L), repeat=N):
        if not is_legal(task, seq):
            continue
        cost, charges = sequence_cost(task, seq)
        if task.charge_limit is not None and charges > task.charge_limit:
            continue
        if task.objective != "error" and best is not None and cost >= best:
            continue
        s = simulate(task, seq)
        if task.objective == "error":
            cost = final_error(task, s)
            if best is not None and cost >= best:
                continue
        if in_box(task, s) and all(in_box(task, simulate(task, seq, ld)) for ld in task.scenarios):
            best, best_seq = cost, seq
    return best, best_seq


def random_legal_sequence(task: SwitchedTask, rng: np.random.Generator) -> list[int]:
    pos = {n: i for i, n in enumerate(task.mode_names)}
    prev, seq = task.initial_mode, []
    for _ in range(task.steps):
        succ = sorted(task.graph[prev], key=pos.get)
        prev = succ[rng.integers(len(succ))]
        seq.append(pos[prev])
    return seq


def random_box_task(rng: np.random.Generator, graph: nx.DiGraph, steps: int,
                    objective: str = "energy", limit: Optional[int] = None) -> SwitchedTask:
    """A random small task on ``graph``: a final box around where a random legal sequence
    ends, 2-30 % wide and shifted by up to half its width (so sometimes infeasible
    under a charge limit), objective ``energy`` or ``switches``."""
    probe = make_task(steps, [(0, 0.0, 1.0), (1, 0.0, 1.0)], graph=graph)
    s = simulate(probe, random_legal_sequence(probe, rng))
    tol = np.abs(s) * rng.uniform(0.02, 0.3, size=2) + np.array([1e-3, 1.0])
    target = s + rng.uniform(-0.5, 0.5, size=2) * tol
    return make_task(steps, [(0, target[0], tol[0]), (1, target[1], tol[1])], graph=graph,
                     objective=objective, charge_limit=limit)


OMEGA_N2 = 3.2e-6 / 1.4e-12  # k/J of the Table 2.1 leg, s^-2


def error_task(rng: np.random.Generator, steps: int, three: bool = False, name: str = "t") -> SwitchedTask:
    """A random small ``minimize error`` task: theta a target only (weight 1, k/J or
    5e4), omega a target with a box half the time, a charge limit 40 % of the time; the
    targets are near the signals of a random legal sequence, so they are reachable."""
    graph = three_level_graph() if three else onoff_graph()
    probe = make_task(steps, [(0, 0.0, 1.0), (1, 0.0, 1.0)], graph=graph)
    s = simulate(probe, random_legal_sequence(probe, rng))
    target = s * rng.uniform(0.7, 1.3, 2)
    tol = abs(s[1]) * 0.5 + 5.0 if rng.random() < 0.5 else np.inf
    limit = int(rng.integers(1, 3)) if rng.random() < 0.4 else None
    task = make_task(steps, [(0, target[0], np.inf), (1, target[1], tol)], graph=graph,
                     objective="error", charge_limit=limit, name=name)
    weights = [float(rng.choice([1.0, OMEGA_N2, 5e4])), 1.0]
    return with_final(task, tuple(replace(r, weight=w) for r, w in zip(final_rows(task), weights)))

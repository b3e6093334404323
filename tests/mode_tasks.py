"""SwitchedTask builders for tests and benchmarks, written directly in Python (no .pzs),
so the Case-2 passes and solvers can be tested independently of the language.

``seven_mode_task`` is the thesis's automaton w1..w7 (eqs 3.16-3.17) on the Table 3.2
micro-actuator; ``random_mode_task`` gives small random instances for cross-checks.
"""
from __future__ import annotations

from dataclasses import replace

import networkx as nx
import numpy as np

from pzc.semantic import model
from pzc.task.discretize import plant_for
from pzc.task.switched import Load, Mode, SwitchedTask
from pzc.task.plant import FinalRow
from pzc.physics.recovery import RecoveryLoop

#: the Table 3.2 actuator as the thesis's chapter-III optimisation models it: without its
#: 3 GΩ leakage (eq 3.13, "not considered in this optimization"), as in
#: examples/recovery_dynamic.pzs; TABLE_32_LEAKY has it
TABLE_32 = model.PhysicalActuator("leg", inertia=1.4e-12, damping=2.7e-10, stiffness=4.4e-6,
                                  gain=2.8e-8, electrical=model.Electrical(1e-9, None))
TABLE_32_LEAKY = replace(TABLE_32, electrical=model.Electrical(1e-9, 3e9))


def _const(n: int, values: dict, keep: tuple = ()) -> tuple[np.ndarray, np.ndarray]:
    """A map setting nodes in ``values`` to constants and keeping the nodes in ``keep``."""
    A, b = np.zeros((n, n)), np.zeros(n)
    for i in keep:
        A[i, i] = 1.0
    for i, v in values.items():
        b[i] = v
    return A, b


def seven_modes(loop: RecoveryLoop, vs: float = 20.0, leakage: float | None = None,
                C: float = 1e-9, Ts: float = 1e-4) -> tuple[Mode, ...]:
    """w1..w7 of eqs 3.16-3.17 over nodes (u, us); w3 is the resonant exchange.

    With the actuator's ``leakage`` R on u, written out mode by mode: u is on the
    supply in w1 and w6 (the supply pays vs²/R·Ts per sample, eq 3.13), grounded in w2
    and w7, and floats in w3, w4 and w5, where it keeps exp(-Ts/(R·C)) of its voltage
    over the sample (the storage us has no leakage)."""
    none = (np.zeros((0, 2)), np.zeros(0))
    d = 1.0 if not leakage else float(np.exp(-Ts / (leakage * C)))
    hold = 0.0 if not leakage else vs**2 / leakage * Ts
    floats = {"w3", "w4", "w5"}
    Ax, bx = loop.affine()
    spec = [
        ("w1", "charge", *_const(2, {0: vs, 1: 0.0}), (0,)),
        ("w2", "drain", *_const(2, {0: 0.0, 1: 0.0}), ()),
        ("w3", "recover", Ax, bx, ()),
        ("w4", "drain", *_const(2, {1: 0.0}, keep=(0,)), ()),
        ("w5", "hold", *_const(2, {}, keep=(0, 1)), ()),
        ("w6", "charge", *_const(2, {0: vs}, keep=(1,)), (0,)),
        ("w7", "drain", *_const(2, {0: 0.0}, keep=(1,)), ()),
    ]
    out = []
    for name, kind, A, b, sup in spec:
        decay = np.array([d if name in floats else 1.0, 1.0])
        out.append(Mode(name, kind, decay[:, None] * A, decay * b, *none, supplied=sup,
                        hold_J=hold if sup else 0.0, decay=decay if leakage else None))
    return tuple(out)


def complete_graph(names) -> nx.DiGraph:
    g = nx.DiGraph()
    g.add_nodes_from(names)
    g.add_edges_from((a, b) for a in names for b in names)
    return g


def seven_mode_task(steps: int = 20, Ts: float = 1e-4, target: float = 0.14,
                    tol: tuple = (0.001, 1.0), L: float = 200e-9, R: float = 2.0,
                    objective: str = "final", charge_limit: int | None = 1,
                    convention: str = "quadratic", actuator=TABLE_32) -> SwitchedTask:
    """Section 3.3.4: maximise us(N) with one supply closing, (0.14 ± 0.001 rad,
    0 ± 1 rad/s) at 2 ms. ``objective="energy"`` gives the minimum-energy variant."""
    C = actuator.electrical.capacitance
    loop = RecoveryLoop(L, R, C, C)
    modes = seven_modes(loop, leakage=actuator.electrical.leakage, C=C, Ts=Ts)
    plant = plant_for(actuator, Ts)
    final = (FinalRow(0, target, tol[0]), FinalRow(1, 0.0, tol[1]))
    load = Load(actuator.name, plant, 0, np.zeros(2), final, C, actuator.electrical.leakage)
    return SwitchedTask(
        name="section_3_3_4", node_names=("u", "us"), capacitances=np.array([C, C]),
        supply=20.0, modes=modes, graph=complete_graph([m.name for m in modes]),
        initial_mode="w2", c0=np.zeros(2), loads=(load,), steps=steps, Ts=Ts,
        objective=objective, sense="maximize" if objective == "final" else "minimize",
        objective_node=1 if objective == "final" else None, energy_convention=convention,
        charge_limit=charge_limit, circuit="recovery")


def random_mode_task(seed: int, steps: int = 5) -> SwitchedTask:
    """A small random instance: random mu, a random sparse mode graph over w1..w7,
    a final box centred on a random legal sequence (feasible unless a drawn charge limit
    rules that sequence out: callers compare with brute_force, which says so)."""
    rng = np.random.default_rng(seed)
    L = float(rng.uniform(50e-9, 2e-6))
    task = seven_mode_task(steps=steps, L=L, objective=str(rng.choice(["energy", "final"])),
                           charge_limit=int(rng.integers(1, 3)) if rng.random() < 0.5 else None,
                           convention=str(rng.choice(["drawn", "quadratic"])))
    names = task.mode_names
    g = nx.DiGraph()
    g.add_nodes_from(names)
    for a in names:
        g.add_edge(a, a)
        for b in names:
            if rng.random() < 0.6:
                g.add_edge(a, b)
    g.add_edge("w2", "w1")
    seq, prev = [], task.mode_index("w2")
    succ = [sorted(names.index(b) for b in g.successors(a)) for a in names]
    charge_at = int(rng.integers(0, max(1, steps - 2)))
    for k in range(steps):
        if k == charge_at:  # one early charging, so the target is never the rest state
            g.add_edge(names[prev], "w1")
            succ[prev] = sorted(set(succ[prev]) | {0})
            prev = 0
        else:
            prev = int(rng.choice(succ[prev]))
        seq.append(prev)
    c = task.run(seq)
    load = task.loads[0]
    phi = task.input_maps()[0]
    final_vals = task.free_responses()[0] + phi @ c[:, load.node]
    tol = np.abs(final_vals) * 0.05 + np.array([2e-4, 2.0])
    final = tuple(FinalRow(i, float(final_vals[i]), float(tol[i])) for i in range(2))
    from dataclasses import replace
    return replace(task, graph=g, loads=(replace(load, final=final),), name=f"random_{seed}")


def brute_force(task: SwitchedTask, tol: float = 1e-9):
    """Every mode sequence of length N, independently of any solver: returns
    (best objective, best sequence) or (None, None) when no sequence is feasible.

    Objective as the task defines it (energy in J in its convention, final node value
    in V, or mode changes); ties keep the first sequence in lexicographic order."""
    import itertools

    phis, frees = task.input_maps(), task.free_responses()
    best, best_seq = None, None
    sign = -1.0 if task.sense == "maximize" else 1.0
    for seq in itertools.product(range(len(task.modes)), repeat=task.steps):
        if not task.legal(seq):
            continue
        cost = task.sequence_cost(seq)
        if task.charge_limit is not None and cost["charges"] > task.charge_limit:
            continue
        c = task.run(seq)
        ok = True
        for load, phi, free in zip(task.loads, phis, frees):
            s = free + phi @ c[:, load.node]
            for row in load.final:
                scale = max(abs(row.lo), abs(row.hi), 1e-12)
                if not row.lo - tol * scale <= s[row.signal] <= row.hi + tol * scale:
                    ok = False
        if not ok:
            continue
        if task.objective == "final":
            value = float(c[-1, task.objective_node])
        elif task.objective == "switches":
            value = float(cost["switches"])
        else:
            value = float(cost["energy_J"])
        if best is None or sign * value < sign * best - 1e-12 * max(1.0, abs(best)):
            best, best_seq = value, list(seq)
    return best, best_seq

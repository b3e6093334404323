"""A level circuit is a switched task with constant modes (A_m = 0, b_m = V_l).

For every example task on a level circuit, :func:`pzc.task.from_levels.level_task` must
give the sequence costs, final signals and legality that a direct recomputation from
its automaton and plant gives, on random sequences (legal and not): the edge and hold
energies of the automaton, the node voltages of the levels and the final signals of
eq 2.7, s(N) = S A^N x0 + sum_k S A^(N-k-1) B V(k).
"""
from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from conftest import EXAMPLES
from pzc.pipeline import load
from pzc.semantic import model
from pzc.task.automaton import build_automaton
from pzc.task.from_levels import level_task


def level_tasks():
    out = []
    for path in sorted(EXAMPLES.glob("*.pzs")):
        spec = load(path)
        for t in spec.tasks.values():
            if not isinstance(spec.circuits[t.circuit], model.ModeCircuit) and t.robust is None:
                out.append(pytest.param(spec, t, id=f"{path.stem}.{t.name}"))
    return out


def random_walks(graph: nx.DiGraph, levels: tuple, initial: str, steps: int, rng, count=40):
    """Random sequences that follow the automaton, plus as many that need not."""
    pos = {lv: i for i, lv in enumerate(levels)}
    succ = {i: [pos[b] for b in graph.successors(lv)] for lv, i in pos.items()}
    walks = []
    for _ in range(count):
        k, seq = pos[initial], []
        for _ in range(steps):
            k = int(rng.choice(succ[k]))
            seq.append(k)
        walks.append(np.array(seq))
        walks.append(rng.integers(0, len(levels), steps))
    return walks


def automaton_cost(graph: nx.DiGraph, levels: tuple, initial: str, seq) -> dict | None:
    """Energy (edge energy + hold energy of the level entered, eq 2.5/2.6), chargings
    (eq 3.21) and level changes of ``seq`` read off the automaton; None when illegal."""
    energy, charges, switches, prev = 0.0, 0, 0, initial
    for k in map(int, seq):
        lv = levels[k]
        if not graph.has_edge(prev, lv):
            return None
        data = graph.edges[prev, lv]
        energy += float(data["energy_J"]) + float(graph.nodes[lv]["hold_J"])
        charges += int(data["charges"])
        switches += int(data["switch"])
        prev = lv
    return {"energy_J": energy, "charges": charges, "switches": switches}


def final_signals(plant, x0: np.ndarray, volts: np.ndarray) -> np.ndarray:
    """Eq 2.7: s(N) = S A^N x0 + sum_k S A^(N-k-1) B u(k), u(k) the volts of step k."""
    A, B, N = plant.A, plant.B, len(volts)
    x = np.linalg.matrix_power(A, N) @ x0
    for k, u in enumerate(volts):
        x = x + np.linalg.matrix_power(A, N - k - 1) @ B * u
    return plant.S @ x


@pytest.mark.parametrize("spec,task", level_tasks())
def test_level_task_costs_and_signals_match_the_automaton(spec, task):
    sw = level_task(spec, task)
    circuit, act = spec.circuits[task.circuit], spec.actuators[task.actuator]
    graph = build_automaton(circuit, act.electrical, task.sample, task.energy)
    levels = tuple(lv.name for lv in circuit.levels)
    volts = np.array([graph.nodes[lv]["voltage"] for lv in levels], float)
    assert sw.is_finite_state and sw.mode_names == levels and len(sw.actuators) == 1
    np.testing.assert_array_equal(sw.mode_values()[:, 0], volts)
    load = sw.actuators[0]
    rows = [r.signal for r in load.final]
    assert [r.signal for r in load.final] == [load.plant.signal_index(f.signal) for f in task.final]
    for seq in random_walks(graph, levels, circuit.initial, task.steps, np.random.default_rng(0)):
        want = automaton_cost(graph, levels, circuit.initial, seq)
        assert sw.legal(seq) == (want is not None)
        if want is None:
            continue
        got = sw.sequence_cost(seq)
        assert got["energy_J"] == pytest.approx(want["energy_J"], rel=1e-12, abs=1e-18)
        assert (got["charges"], got["switches"]) == (want["charges"], want["switches"])
        signals = final_signals(load.plant, load.x0, volts[seq])
        np.testing.assert_allclose(sw.final_signals(seq), signals[rows], rtol=1e-9, atol=1e-12)

"""The independent check (pzc/check.py) on both kinds of switched task: a level circuit
(Case 1, every A_m = 0, from tests/brute.py) and the seven-mode recovery circuit
(Case 2, tests/mode_tasks.py). The same properties for both: the recount is the
graph's, the final state of the continuous model agrees with an independent step-by-step
simulation, illegal sequences and missed boxes fail, robust scenario loads are checked
too, and the solver's circuit state is compared with the re-run."""
from __future__ import annotations

from dataclasses import replace

import networkx as nx
import numpy as np
import pytest

import brute
import mode_tasks
import pzc.pipeline as api
from pzc.check import BOX_SLACK, EXACT, STIFF_STEPS, check, integrate, objective_value, recursion, sequence_cost
from pzc.task.plant import FinalRow

KINDS = ["levels", "circuit"]


def level_task():
    """(task, the same task for tests/brute.py's graph prices)."""
    task = brute.make_task(12, [(0, 0.1, 0.05), (1, 0.0, 50.0)], graph=brute.three_level_graph())
    return task, task


def circuit_task():
    return mode_tasks.seven_mode_task(steps=12, objective="energy", charge_limit=None), None


def random_walk(task, rng) -> list[int]:
    """A legal mode sequence: random successors whose guards hold."""
    succ, prev, c, seq = task.successors(), task.mode_index(task.initial_mode), task.c0.astype(float), []
    for _ in range(task.steps):
        m = int(rng.choice([m for m in succ[prev] if task.modes[m].allows(c)]))
        c, prev = task.modes[m].apply(c), m
        seq.append(m)
    return seq


def stepped_finals(task, seq) -> list[np.ndarray]:
    """Per load, S x(N) by stepping x <- A x + B u with u the node voltage from the maps
    applied by hand (not task.run)."""
    c, volts = task.c0.astype(float), []
    for m in seq:
        c = task.modes[m].A @ c + task.modes[m].b
        volts.append(c.copy())
    out = []
    for ld in task.loads:
        x = ld.x0.astype(float)
        for v in volts:
            x = ld.plant.A @ x + ld.plant.B * v[ld.node]
        out.append(ld.plant.S @ x)
    return out


@pytest.fixture(params=KINDS)
def kind(request):
    return request.param


def make(kind):
    return level_task() if kind == "levels" else circuit_task()


def test_recount_and_final_state_agree_with_an_independent_simulation(kind):
    task, level = make(kind)
    rng = np.random.default_rng(3)
    for _ in range(5):
        seq = random_walk(task, rng)
        got = check(task, seq)
        s = stepped_finals(task, seq)[0]
        names = task.loads[0].plant.signal_names
        assert [got.final[n] for n in names] == pytest.approx(list(s), rel=1e-7, abs=1e-9)
        assert got.method.startswith(EXACT)
        assert got.method.endswith("circuit re-run from the mode maps") == (kind == "circuit")
        assert got.legal and got.cost.legal and got.max_deviation < 1e-6
        assert got.signals.shape == (task.steps + 1, len(names))
        assert got.circuit.shape == (task.steps, task.n_nodes)
        for row in task.loads[0].final:
            slack = BOX_SLACK * row.tolerance
            assert got.inside[names[row.signal]] == bool(row.lo - slack <= got.final[names[row.signal]]
                                                         <= row.hi + slack)
        assert got.ok == all(got.inside.values())
        if level is not None:  # the graph's own prices (tests/brute.py)
            energy, charges = brute.sequence_cost(level, seq)
            assert (got.cost.energy_J, got.cost.charges) == (pytest.approx(energy, rel=1e-12), charges)
        else:
            counted = task.sequence_cost(seq)
            assert got.cost.energy_J == pytest.approx(counted["energy_J"], rel=1e-12)
            assert got.cost.charges == counted["charges"]
        assert objective_value(task, got) == pytest.approx(got.cost.energy_J, rel=0)


def test_an_illegal_step_fails_the_check_at_that_step(kind):
    task, _ = make(kind)
    seq = random_walk(task, np.random.default_rng(1))
    k = 4
    graph = nx.DiGraph(task.graph)
    graph.remove_edge(task.mode_names[seq[k - 1]], task.mode_names[seq[k]])
    bad = replace(task, graph=graph)
    got = check(bad, seq)
    assert not got.legal and not got.ok
    assert got.cost.illegal_step == k and np.isnan(got.cost.energy_J)
    assert objective_value(bad, got) is None
    assert sequence_cost(bad, seq[:k]).legal


def test_a_missed_box_is_named(kind):
    task, _ = make(kind)
    seq = random_walk(task, np.random.default_rng(2))
    load = task.loads[0]
    far = (FinalRow(0, 10.0, 0.01), FinalRow(1, 0.0, 1e9))
    got = check(replace(task, loads=(replace(load, final=far),)), seq)
    assert not got.ok and got.legal and got.outside == ["theta"]


def test_robust_scenario_loads_are_checked_but_not_reported_as_the_actuator(kind):
    """A scenario load (eq 2.14) with a stiffer plant: its rows decide ``ok`` and are
    listed apart (``scenario_inside``, ``outside``); ``final`` keeps the actuator's."""
    task, _ = make(kind)
    seq = random_walk(task, np.random.default_rng(5))
    load = task.loads[0]
    s = stepped_finals(task, seq)[0]
    boxed = tuple(FinalRow(i, float(s[i]), 1e-6 + 1e-3 * abs(s[i])) for i in range(2))
    nominal = replace(load, final=boxed)
    stiffer = replace(nominal, name="leg#w1", scenario="w1", plant=replace(
        load.plant, A=load.plant.A @ load.plant.A, Ac=None, Bc=None))
    got = check(replace(task, loads=(nominal, stiffer)), seq)
    assert set(got.final) == {"theta", "omega"} and all(got.inside.values())
    assert set(got.scenario_inside) == {"leg#w1.theta", "leg#w1.omega"}
    assert not got.ok and got.outside == [k for k, ok in got.scenario_inside.items() if not ok]
    assert len(got.states) == 2
    # the nominal plant as its own scenario passes
    same = replace(nominal, name="leg#w2", scenario="w2")
    assert check(replace(task, loads=(nominal, same)), seq).ok


def test_the_solvers_state_is_compared_with_the_re_run(kind):
    task, _ = make(kind)
    seq = random_walk(task, np.random.default_rng(4))
    run = task.run(seq)
    assert check(task, seq).state_deviation is None
    assert check(task, seq, run).state_deviation == 0.0
    assert check(task, seq, run + 1e-3).state_deviation == pytest.approx(1e-3)
    assert check(task, seq, run[:-1]).state_deviation is None  # another shape: not comparable


STIFF = """
actuator joint {
    transfer    1 / (5.0039e-5*s^2 + 1e6*s + 164.6091)
    output      rad
    capacitance 1 nF
}
circuit levels {
    supply 20 V
    level off 0 V
    level on  20 V
    off -> on  charge
    on  -> off drain
}
circuit circuit {
    supply 20 V
    node u
    mode off drain  { u = 0 V }
    mode on  charge { u = supply }
    initial off
}
task t {
    actuator joint
    circuit  CIRCUIT
    sample   0.1 ms
    steps    20
    final    y 0 rad +- 1 rad
    minimize energy
}
"""


def test_a_stiff_actuator_is_solved_exactly_and_agrees_with_the_recursion(kind):
    """Found by fuzzing: a damping of 1e6 in a transfer function puts a pole at -2e10 1/s,
    and the explicit DOP853 run never finished (the ``ode`` integrator now takes Radau
    there). Both integrators' final state must equal the ZOH recursion's, and the
    compile's check passes, on both kinds."""
    spec = api.loads(STIFF.replace("CIRCUIT", kind))
    plant = api.build(spec, "t").switched.loads[0].plant
    assert np.max(np.abs(np.linalg.eigvals(plant.Ac))) * plant.Ts > STIFF_STEPS  # really stiff
    u = np.array([20.0] * 5 + [0.0] * 10 + [20.0] * 5)
    x0 = np.zeros(plant.Ac.shape[0])
    for integrator in ("exact", "ode"):
        assert integrate(plant, x0, u, integrator) == pytest.approx(recursion(plant, x0, u)[-1], rel=1e-6,
                                                                    abs=1e-15), integrator
    result = api.compile(spec, task="t", backend="enumerate")
    assert result.status == "optimal" and result.checked

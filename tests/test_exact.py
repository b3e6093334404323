"""The exact solvers of the ``enumerate`` back end against independent brute forces, for
both kinds of switched task: finite-state tasks (level circuits built through
pzc.task.from_levels, and mode circuits whose modes all set constant voltages) go to
the meet in the middle (pzc.solvers.dp_finite, thesis 2.4); circuits with a continuous
state go to the circuit DP (pzc.solvers.dp_circuit, thesis Case 2).

The references share no code with the solvers: tests/brute.py walks every level
sequence of a level task and steps x <- A x + B u; tests/mode_tasks.py walks every mode
sequence of any SwitchedTask through its own run/legal/sequence_cost.
"""
from __future__ import annotations

import itertools
import time
from dataclasses import replace
from functools import lru_cache

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import brute
import mode_tasks
from conftest import EXAMPLES
from brute import in_box, is_legal, make_task, onoff_graph, sequence_cost, simulate, three_level_graph
from mode_tasks import random_mode_task, seven_mode_task
from pzc.diagnose import shortest_feasible_steps
from pzc.ir import Status
from pzc.solvers import get_backend
from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.solvers.dp_circuit import solve_circuit
from pzc.solvers.enumerate import EnumerateBackend
from pzc.task.plant import FinalRow
from pzc.task.switched import Load, Mode, SwitchedTask

OPTS = SolveOptions()
FINITE, CIRCUIT = "meet-in-the-middle", "enumerate (exact DP)"


def solve(task, **kw):
    """The ``enumerate`` back end on a switched task."""
    return EnumerateBackend(**kw).solve(None, task, OPTS)


# ------------------------------------------------------------------ level tasks (Case 1)
def check_level_solution(task, sol):
    """Legal, inside the box by an independent simulation, objective re-priced."""
    assert sol.status is Status.OPTIMAL, sol.message
    seq = [int(i) for i in sol.levels]
    assert len(seq) == task.steps
    assert is_legal(task, seq)
    assert in_box(task, simulate(task, seq), slack=1.01)
    cost, charges = sequence_cost(task, seq)
    assert sol.objective == pytest.approx(cost, rel=1e-12, abs=1e-300)
    if task.charge_limit is not None:
        assert charges <= task.charge_limit


def random_level_task(rng: np.random.Generator, *, feasible: bool = True):
    three = rng.random() < 0.5
    graph = three_level_graph() if three else onoff_graph()
    N = int(rng.integers(4, 10 if three else 13))
    initial = str(rng.choice(["off", "on"] if three else ["off", "off", "on"]))
    objective = str(rng.choice(["energy", "switches"]))
    limit = None if rng.random() < 0.4 else int(rng.integers(0, 3))
    probe = make_task(N, [], graph=graph, initial_level=initial)
    # signal scales from the all-on response, targets from a random legal sequence
    on = simulate(make_task(N, [], graph=graph, initial_level="on"), [probe.mode_index("on")] * N)
    seq = brute.random_legal_sequence(probe, rng)
    s = simulate(probe, seq)
    rows = []
    for sig in ([0, 1] if rng.random() < 0.7 else [int(rng.integers(2))]):
        scale = max(abs(on[sig]), 1e-12)
        tol = scale * 10 ** rng.uniform(-3, -0.5)
        target = s[sig] + rng.uniform(-0.9, 0.9) * tol
        if not feasible:
            target = 3 * scale * (1 if rng.random() < 0.5 else -1)
        rows.append((sig, float(target), float(tol)))
    return make_task(N, rows, graph=graph, initial_level=initial, objective=objective,
                     charge_limit=limit)


# ------------------------------------------------------------------ circuit tasks (Case 2)
def final_signals(task, seq):
    """Final signals per load by stepping each plant x <- A x + B u (not via Phi)."""
    c = task.run(seq)
    out = []
    for load in task.loads:
        x = np.array(load.x0, float)
        for k in range(task.steps):
            x = load.plant.A @ x + load.plant.B * c[k, load.node]
        out.append(load.plant.S @ x)
    return out


def assert_meets_box(task, seq, rel=1e-9):
    for load, s in zip(task.loads, final_signals(task, seq)):
        for row in load.final:
            slack = rel * max(abs(row.lo), abs(row.hi), 1e-12) * 1.01 + 1e-15
            assert row.lo - slack <= s[row.signal] <= row.hi + slack, (load.name, row, s)


def objective_of(task, seq):
    cost = task.sequence_cost(seq)
    if task.objective == "final":
        return float(task.run(seq)[-1, task.objective_node])
    if task.objective == "switches":
        return float(cost["switches"])
    return float(cost["energy_J"])


def check_switched_solution(task, sol, best):
    """Legal, within the charge limit, every load in its box, objective recounted and
    equal to the brute-force optimum ``best``."""
    assert sol.status is Status.OPTIMAL, sol.message
    seq = [int(m) for m in sol.levels]
    assert len(seq) == task.steps and task.legal(seq)
    if task.charge_limit is not None:
        assert task.sequence_cost(seq)["charges"] <= task.charge_limit
    assert_meets_box(task, seq)
    assert sol.objective == pytest.approx(objective_of(task, seq), rel=1e-12, abs=1e-300)
    assert sol.objective == pytest.approx(best, rel=1e-9, abs=1e-15)


def variant(seed: int, steps: int):
    """random_mode_task plus variations: other objective/convention, tighter or
    unreachable boxes (so some instances are infeasible)."""
    task = random_mode_task(seed, steps=steps)
    rng = np.random.default_rng(1000 + seed)
    kind = seed % 5
    if kind == 1:
        task = replace(task, objective="switches", sense="minimize", objective_node=None)
    elif kind == 2:  # minimise energy in the other convention, charge limit 1
        conv = "drawn" if task.energy_convention == "quadratic" else "quadratic"
        task = replace(task, objective="energy", sense="minimize", objective_node=None,
                       energy_convention=conv, charge_limit=1)
    elif kind == 3:  # shift the box off its centre sequence, with tight tolerances
        load = task.loads[0]
        rows = tuple(FinalRow(r.signal, r.target * (1 + rng.uniform(0.05, 0.4)), r.tolerance * 0.05)
                     for r in load.final)
        task = replace(task, loads=(replace(load, final=rows),))
    elif kind == 4:  # the final-value objective, minimised, on the storage node
        task = replace(task, objective="final", sense="minimize", objective_node=1)
    return task


# ------------------------------------------------------- finite-state mode circuits
def constant_mode_task(seed: int, steps: int = 5) -> SwitchedTask:
    """A finite-state mode circuit that is not a level circuit: two nodes (u, us), modes
    that set both to constants, supplied nodes priced by the state part W of the energy
    (not by edge constants), a guard, a start state c0 that is no mode's value, a random
    mode graph, and a box around a random legal sequence."""
    rng = np.random.default_rng(seed)
    C, vs = brute.C, brute.VS
    none = (np.zeros((0, 2)), np.zeros(0))
    spec = [("charge", "charge", (vs, 0.0), (0,), none),
            ("half", "recover", (vs / 2, vs / 2), (), (np.array([[-1.0, 0.0]]), np.array([-vs / 2]))),
            ("top", "charge", (vs, vs / 2), (0,), none),
            ("ground", "drain", (0.0, 0.0), (), none)]
    modes = tuple(Mode(name, kind, np.zeros((2, 2)), np.array(b, float), *guard, supplied=sup)
                  for name, kind, b, sup, guard in spec)  # "half" needs u(k-1) >= vs/2
    names = [m.name for m in modes]
    g = nx.DiGraph()
    g.add_nodes_from(names)
    g.add_edges_from((a, b) for a in names for b in names if a == b or rng.random() < 0.7)
    g.add_edge("ground", "charge")
    plant = brute.leg_plant()
    load = Load("leg", plant, 0, np.zeros(2), (), C, None)
    task = SwitchedTask(
        name=f"constant_{seed}", node_names=("u", "us"), capacitances=np.array([C, C]), supply=vs,
        modes=modes, graph=g, initial_mode="ground", c0=np.array([vs / 4, 0.0]), loads=(load,),
        steps=steps, Ts=brute.TS, objective=str(rng.choice(["energy", "switches"])),
        energy_convention=str(rng.choice(["drawn", "quadratic"])),
        charge_limit=None if rng.random() < 0.5 else int(rng.integers(1, 3)))
    succ, prev, seq = task.successors(), task.mode_index("ground"), []
    for _ in range(steps):
        options = [m for m in succ[prev] if modes[m].allows(task.run(seq)[-1] if seq else task.c0)]
        prev = int(rng.choice(options))
        seq.append(prev)
    free = task.free_response(load) + task.input_map(load) @ task.run(seq)[:, 0]
    tol = np.abs(free) * rng.uniform(0.02, 0.2, 2) + np.array([1e-4, 1.0])
    final = tuple(FinalRow(i, float(free[i] + rng.uniform(-0.5, 0.5) * tol[i]), float(tol[i]))
                  for i in range(2))
    return replace(task, loads=(replace(load, final=final),))


# ======================================================= both kinds: exact = brute force
@lru_cache(maxsize=None)
def _level_case(seed):
    task = random_level_task(np.random.default_rng(seed))
    return task, brute.brute_force(task)[0], task


@lru_cache(maxsize=None)
def _circuit_case(seed, steps):
    task = variant(seed, steps)
    return task, mode_tasks.brute_force(task)[0], None


CIRCUIT_CASES = [(s, 4) for s in range(9)] + [(s, 5) for s in range(9, 15)]
BOTH = ([pytest.param("levels", s, id=f"levels-{s}") for s in range(60)]
        + [pytest.param("circuit", (s, n), id=f"circuit-{s}-{n}") for s, n in CIRCUIT_CASES]
        + [pytest.param("constant", s, id=f"constant-{s}") for s in range(12)])


def _case(kind, arg):
    if kind == "levels":
        return _level_case(arg)
    if kind == "circuit":
        return _circuit_case(*arg)
    task = constant_mode_task(arg)
    return task, mode_tasks.brute_force(task)[0], None


@pytest.mark.parametrize("kind,arg", BOTH)
def test_optimum_equals_brute_force(kind, arg):
    sw, best, discrete = _case(kind, arg)
    assert sw.is_finite_state == (kind != "circuit")
    sol = EnumerateBackend().solve(None, sw, OPTS)
    assert sol.solver == (CIRCUIT if kind == "circuit" else FINITE)
    if best is None:
        assert sol.status is Status.INFEASIBLE, (sol.objective, sol.levels)
        assert sol.levels is None and sol.message
        if kind == "circuit":
            assert sol.info["certified"]
        return
    if discrete is not None:  # the level task's own independent checks
        check_level_solution(discrete, sol)
        assert sol.objective == pytest.approx(best, rel=1e-9, abs=1e-300)
    else:
        check_switched_solution(sw, sol, best)
    if kind == "circuit":
        assert sol.info["certified"]


@pytest.mark.parametrize("kind,arg", [p for p in BOTH if p.values[0] != "circuit"][::3])
def test_both_searches_agree_on_finite_state_tasks(kind, arg):
    """The circuit DP takes any switched task: on a finite-state one it must find the
    meet in the middle's optimum (each proves its own)."""
    sw, best, _ = _case(kind, arg)
    mitm, dp = EnumerateBackend().solve(None, sw, OPTS), solve_circuit(sw, OPTS)
    assert mitm.status == dp.status
    if best is not None:
        assert dp.objective == pytest.approx(mitm.objective, rel=1e-9, abs=1e-15)


def test_cases_cover_everything():
    """The instances above include every objective, both conventions, charge limits on
    and off, and infeasible ones, on both kinds."""
    tasks = [variant(s, n) for s, n in CIRCUIT_CASES]
    assert {t.objective for t in tasks} == {"energy", "final", "switches"}
    assert {t.energy_convention for t in tasks if t.objective == "energy"} == {"drawn", "quadratic"}
    assert {t.sense for t in tasks if t.objective == "final"} == {"maximize", "minimize"}
    assert {t.charge_limit is None for t in tasks} == {True, False}
    assert any(mode_tasks.brute_force(t)[0] is None for t in tasks if t.steps == 4)
    const = [constant_mode_task(s) for s in range(12)]
    assert {t.objective for t in const} == {"energy", "switches"}
    assert {t.energy_convention for t in const} == {"drawn", "quadratic"}
    assert {t.charge_limit is None for t in const} == {True, False}
    levels = [_level_case(s) for s in range(60)]
    assert any(best is None for _, best, _ in levels) and any(best is not None for _, best, _ in levels)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [20, 21, 22, 23])
def test_dp_equals_brute_force_six_steps(seed):
    task = variant(seed, 6)
    best, _ = mode_tasks.brute_force(task)
    sol = solve_circuit(task, OPTS)
    if best is None:
        assert sol.status is Status.INFEASIBLE
    else:
        assert sol.status is Status.OPTIMAL
        assert sol.objective == pytest.approx(best, rel=1e-9, abs=1e-15)


# ============================================== what the task type adds, on both kinds
@lru_cache(maxsize=None)
def robust_case(seed):
    """A random on-off task plus the same leg started off its rest state by up to one
    theta tolerance, as a robust scenario load (thesis eq 2.14): (nominal task, switched
    task with both loads, brute-force optima of both)."""
    rng = np.random.default_rng(500 + seed)
    nominal = brute.random_box_task(rng, onoff_graph(), int(rng.integers(6, 10)))
    leg = brute.actuator(nominal)
    offset = np.array([rng.uniform(-1, 1) * leg.final[0].tolerance, 0.0])
    sw = brute.with_scenario(nominal, leg.plant, offset, "shifted")
    return nominal, sw, brute.brute_force(nominal)[0], mode_tasks.brute_force(sw)[0]


@pytest.mark.parametrize("seed", range(8))
def test_robust_scenario_loads_must_all_meet_their_boxes(seed):
    """The meet in the middle keeps every load in its box, at the brute force's optimum
    over all loads, and never below the nominal optimum."""
    nominal, sw, nominal_best, best = robust_case(seed)
    assert len(sw.loads) == 2 and sw.scenarios[0].scenario == "shifted"
    sol = solve(sw)
    if best is None:
        assert sol.status is Status.INFEASIBLE
        return
    check_switched_solution(sw, sol, best)
    assert nominal_best is not None and sol.objective >= nominal_best * (1 - 1e-12)


def test_robust_cases_bind_and_fail():
    """Among the cases above the scenario raises the optimum, makes a task infeasible,
    and changes nothing."""
    outcomes = [robust_case(s)[2:] for s in range(8)]
    assert any(b is None for _, b in outcomes)
    assert any(b is not None and b > n * (1 + 1e-6) for n, b in outcomes)
    assert any(b is not None and b == pytest.approx(n, rel=1e-12) for n, b in outcomes)


def _with_edge_costs(task, seed):
    """Random constant energies on the edges (as a level automaton has), and on a third
    of the edges the supply-closing flag flipped (the edge, not the mode kind, decides)."""
    rng = np.random.default_rng(seed)
    g = nx.DiGraph(task.graph)
    unit = float(task.capacitances[0]) * task.supply**2
    for a, b in g.edges:
        g.edges[a, b]["energy_J"] = float(rng.uniform(0, 0.3) * unit) if rng.random() < 0.5 else 0.0
        closes = task.is_charge(task.mode_index(b)) and not task.is_charge(task.mode_index(a))
        g.edges[a, b]["charges"] = int(closes != (rng.random() < 0.3))
    return replace(task, graph=g, objective="energy", sense="minimize", objective_node=None,
                   energy_convention="drawn", charge_limit=1 if seed % 2 else None)


@pytest.mark.parametrize("seed", range(6))
def test_edge_constants_and_closings_count_on_circuits(seed):
    task = _with_edge_costs(random_mode_task(seed, steps=4), seed)
    assert any(d["energy_J"] > 0 for _, _, d in task.edges())
    best, _ = mode_tasks.brute_force(task)
    sol = solve(task)
    assert sol.solver == CIRCUIT
    if best is None:
        assert sol.status is Status.INFEASIBLE
    else:
        check_switched_solution(task, sol, best)


@pytest.mark.parametrize("seed,direction", [(3, 1.0), (10, 1.0), (4, -1.0), (7, -1.0)])
def test_guards_are_respected(seed, direction):
    """A guard on the exchange (direction +1: only from the actuator into the storage,
    u >= us; -1: only back, us >= u, which removes the recovery the unguarded optimum of
    seeds 4 and 7 uses): the DP must skip guarded moves exactly as the brute force
    (SwitchedTask.legal) does."""
    task = random_mode_task(seed, steps=4)
    modes = list(task.modes)
    i = task.mode_index("w3")
    modes[i] = replace(modes[i], G=np.array([[-direction, direction]]), h=np.array([0.0]))
    task = replace(task, modes=tuple(modes))
    best, _ = mode_tasks.brute_force(task)
    sol = solve_circuit(task, OPTS)
    if direction < 0:
        assert sol.info["guard_blocked"] > 0
    if best is None:
        assert sol.status is Status.INFEASIBLE
    else:
        assert sol.status is Status.OPTIMAL and task.legal([int(m) for m in sol.levels])
        assert sol.objective == pytest.approx(best, rel=1e-9, abs=1e-15)


def test_finite_state_guard_and_start_state_are_respected():
    """On the constant-mode circuit, "half" needs u(k-1) >= vs/2 and the first step
    starts from c0 = (vs/4, 0), which is no mode's value: the answer is legal and its
    first charging is priced from vs/4, not from the ground mode's 0 V."""
    for seed in range(12):
        task = constant_mode_task(seed)
        sol = solve(task)
        if sol.status is Status.OPTIMAL:
            seq = [int(m) for m in sol.levels]
            assert task.legal(seq)
            assert sol.objective == pytest.approx(objective_of(task, seq), rel=1e-12, abs=1e-300)
    base = constant_mode_task(0)
    g = nx.DiGraph()
    g.add_nodes_from(base.mode_names)
    g.add_edge("ground", "charge")
    sol = solve(replace(base, graph=g, steps=1, objective="energy", energy_convention="drawn",
                        charge_limit=None, loads=(replace(base.loads[0], final=()),)))
    C, vs = brute.C, brute.VS
    assert list(sol.levels) == [0] and sol.objective == pytest.approx(C * vs * (vs - vs / 4), rel=1e-12)


def test_dispatch_by_what_the_task_is():
    """Finite-state tasks go to the meet in the middle unless they maximise a node's last
    value (the circuit DP's objective); the others go to the circuit DP."""
    level = make_task(6, [(0, 0.05, 0.02)])
    assert solve(level).solver == FINITE
    final = replace(constant_mode_task(2), objective="final", sense="maximize", objective_node=1)
    sol = solve(final)
    assert sol.solver == CIRCUIT and sol.status is Status.OPTIMAL
    assert sol.objective == pytest.approx(mode_tasks.brute_force(final)[0])
    assert solve(seven_mode_task(steps=6, target=0.0, tol=(0.5, 500.0))).solver == CIRCUIT


@pytest.mark.parametrize("task,name", [(make_task(4, []), FINITE), (seven_mode_task(), CIRCUIT)],
                         ids=["levels", "circuit"])
def test_unknown_solver_refused(task, name):
    with pytest.raises(BackendRefused, match=name.replace("(", r"\(").replace(")", r"\)")):
        EnumerateBackend().solve(None, task, SolveOptions(solver="cplex"))


def test_minimize_error_on_a_circuit_is_refused():
    task = replace(seven_mode_task(), objective="error", sense="minimize", objective_node=None)
    with pytest.raises(BackendRefused, match="fixed levels"):
        solve(task)


def test_protocol_and_registry():
    be = get_backend("enumerate")
    assert isinstance(be, EnumerateBackend)
    assert be.name == "enumerate"
    assert be.capabilities == frozenset({"integer", "quadratic", "exact", "task"})
    assert be.requires == ("numpy", "scipy")
    assert be.default_solver == "meet-in-the-middle"
    assert be.available()


# ================================================================= infeasibility
@pytest.mark.parametrize("seed", range(8))
def test_unreachable_targets_are_infeasible_for_both(seed):
    task = random_level_task(np.random.default_rng(1000 + seed), feasible=False)
    assert brute.brute_force(task) == (None, None)
    sol = solve(task)
    assert sol.status is Status.INFEASIBLE
    assert "can only reach" in sol.message  # the reachable range of the signal


def test_unreachable_range_is_reported_before_refusing():
    sol = solve(make_task(80, [(0, 5.0, 0.01)]))
    assert sol.status is Status.INFEASIBLE
    assert sol.message.startswith("theta can only reach [")


@pytest.mark.parametrize("three", [False, True])
def test_box_between_reachable_points_names_the_needed_widening(three):
    g = three_level_graph() if three else onoff_graph()
    task = make_task(8, [(0, 0.15, 1e-7), (1, 0.0, 1e-3)], graph=g)
    assert brute.brute_force(task) == (None, None)
    sol = solve(task)
    assert sol.status is Status.INFEASIBLE
    assert "no legal level sequence" in sol.message and "times wider" in sol.message
    d = sol.info["tolerance_factor_needed"]
    assert d > 1
    wider = make_task(8, [(0, 0.15, 1e-7 * d * 1.001), (1, 0.0, 1e-3 * d * 1.001)], graph=g)
    check_level_solution(wider, solve(wider))
    narrower = make_task(8, [(0, 0.15, 1e-7 * d * 0.99), (1, 0.0, 1e-3 * d * 0.99)], graph=g)
    assert solve(narrower).status is Status.INFEASIBLE


def test_infeasible_circuit_says_so():
    task = seven_mode_task(target=0.5)  # beyond anything 20 V can reach in 2 ms
    sol = solve_circuit(task, OPTS)
    assert sol.status is Status.INFEASIBLE and sol.info["certified"]
    assert "20 steps" in sol.message and "1 closing" in sol.message


# ======================================================================= refusals
def test_refuses_huge_horizon_with_count_and_advice():
    task = make_task(80, [(0, 0.3, 0.03), (1, 0.0, 50.0)])
    with pytest.raises(BackendRefused) as err:
        solve(task)
    msg = str(err.value)
    assert "--backend highs" in msg
    assert f"{2**40:,}" in msg  # 80 on-off steps split 40 + 40
    with pytest.raises(BackendRefused, match="1,024"):
        solve(make_task(20, [(0, 0.3, 0.03)]), max_half_paths=100)


def test_too_large_circuit_is_refused():
    # maximise us with a wide box and no charge limit: thousands of live states
    wide = seven_mode_task(steps=20, tol=(0.02, 50.0), charge_limit=None)
    with pytest.raises(BackendRefused, match=r"[\d,]+ distinct reachable states after step \d+ "
                                             r"of 20 \(budget 2,000 per step\)"):
        solve_circuit(wide, OPTS, max_states=2000)
    with pytest.raises(BackendRefused, match=r"states expanded .*budget 5,000"):
        solve_circuit(wide, OPTS, max_expanded=5000)
    with pytest.raises(BackendRefused, match=r"time limit"):
        EnumerateBackend().solve(None, seven_mode_task(), SolveOptions(time_limit=1e-9))


# ======================================================= the shortest feasible horizon
def _mode_scan(seed):
    task = random_mode_task(seed, steps=4)
    return task, 5, [n for n in range(1, 6) if mode_tasks.brute_force(replace(task, steps=n))[0] is not None]


def _level_scan():
    task = make_task(12, [(0, 0.1, 0.01), (1, 0.0, 50.0)])
    scan = [n for n in range(1, 13) if brute.brute_force(replace(task, steps=n))[0] is not None]
    return task, 12, scan


@pytest.mark.parametrize("make", [lambda: _mode_scan(2), lambda: _mode_scan(7), _level_scan],
                         ids=["circuit-2", "circuit-7", "levels"])
def test_shortest_horizon_matches_brute_scan(make):
    task, cap, scan = make()
    expected = scan[0] if scan else None
    got = shortest_feasible_steps(task, cap)
    assert got == expected
    if got is None or task.is_finite_state:
        return
    # monotone-consistent: N-1 infeasible, N feasible (proven)
    assert solve_circuit(replace(task, steps=got), OPTS, feasible_only=True).status is Status.FEASIBLE
    if got > 1:
        assert solve_circuit(replace(task, steps=got - 1), OPTS).status is Status.INFEASIBLE
        # a horizon cap below the answer gives None
        assert shortest_feasible_steps(task, got - 1) is None


def two_actuator_task(us0: float, steps: int = 30):
    """Section 3.3.6: a second Table 3.2 actuator on the storage node, from
    (0.15 rad, 0 rad/s) to (0 +- 0.001 rad, 0 +- 1 rad/s), the first from rest to
    (0.15 +- 0.001 rad, 0 +- 1 rad/s); storage = the actuator's 1 nF; no charge limit."""
    base = seven_mode_task(steps=steps, target=0.15, objective="energy", charge_limit=None)
    a1 = base.loads[0]
    a2 = Load("leg2", a1.plant, 1, np.array([0.15, 0.0]),
              (FinalRow(0, 0.0, 0.001), FinalRow(1, 0.0, 1.0)), a1.capacitance, a1.leakage)
    return replace(base, loads=(a1, a2), c0=np.array([0.0, us0]), name="section_3_3_6")


@pytest.mark.slow
@pytest.mark.parametrize("us0,expected", [(0.0, 15), (20.0, 14)])
def test_two_actuators_shortest_horizon(us0, expected):
    task = two_actuator_task(us0)
    sol = solve_circuit(task, OPTS, feasible_only=True)
    assert sol.status is Status.FEASIBLE  # feasible at 3 ms
    assert_meets_box(task, [int(m) for m in sol.levels])
    t0 = time.perf_counter()
    assert shortest_feasible_steps(task, 30) == expected
    print(f"\n3.3.6 from us = {us0} V: shortest {expected} steps in {time.perf_counter() - t0:.2f} s")


# ======================================================== level tasks: pinned cases
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    N=st.integers(4, 11),
    frac=st.floats(0.0, 1.0),
    rel_tol=st.floats(1e-3, 0.3),
    omega_tol=st.floats(1.0, 400.0),
    objective=st.sampled_from(["energy", "switches"]),
    limit=st.sampled_from([None, 0, 1, 2]),
)
def test_onoff_hypothesis(N, frac, rel_tol, omega_tol, objective, limit):
    reach = simulate(make_task(N, []), [1] * N)[0]  # all-on theta
    target = frac * reach
    task = make_task(N, [(0, target, rel_tol * reach), (1, 0.0, omega_tol)],
                     objective=objective, charge_limit=limit)
    ref, _ = brute.brute_force(task)
    sol = solve(task)
    if ref is None:
        assert sol.status is Status.INFEASIBLE
    else:
        check_level_solution(task, sol)
        assert sol.objective == pytest.approx(ref, rel=1e-9, abs=1e-300)


def test_three_level_legality_is_respected():
    # mid is not reachable from on: starting at on, mid needs on -> off -> mid
    g = three_level_graph()
    task = make_task(6, [], graph=g, initial_level="on", objective="switches")
    sol = solve(task)
    check_level_solution(task, sol)
    assert sol.objective == 0  # hold on
    seq_target = [2, 0, 1, 1, 1, 1]  # on, off, mid, ...
    names = task.mode_names
    assert names == ("off", "mid", "on")
    s = simulate(task, seq_target)
    task = make_task(6, [(0, s[0], 1e-6 * abs(s[0])), (1, s[1], 1e-6 * abs(s[1]))], graph=g,
                     initial_level="on", objective="switches")
    ref, _ = brute.brute_force(task)
    sol = solve(task)
    check_level_solution(task, sol)
    assert sol.objective == pytest.approx(ref)


def test_matches_vectorised_brute_force_at_16_steps():
    """2^16 sequences simulated at once (x <- A x + B u), not through the input map."""
    N = 16
    task = make_task(N, [(0, 0.2, 0.01), (1, 0.0, 30.0)])
    seqs = np.array(list(itertools.product((0, 1), repeat=N)), dtype=np.int64)
    V = np.array([0.0, 20.0])
    X = np.zeros((len(seqs), 2))
    A, B = brute.actuator(task).plant.A, brute.actuator(task).plant.B
    for k in range(N):
        X = X @ A.T + V[seqs[:, k]][:, None] * B
    ok = (np.abs(X[:, 0] - 0.2) <= 0.01 * (1 + 1e-9)) & (np.abs(X[:, 1]) <= 30.0)
    hold = 20.0**2 / 3e9 * 1e-4
    rises = (np.diff(np.concatenate([np.zeros((len(seqs), 1), np.int64), seqs], axis=1), axis=1) == 1).sum(1)
    cost = rises * 1e-9 * 20.0 * 20.0 + seqs.sum(1) * hold
    assert ok.any()
    sol = solve(task)
    check_level_solution(task, sol)
    assert sol.objective == pytest.approx(cost[ok].min(), rel=1e-9)


def test_thesis_25_step_task():
    # 2.5 ms horizon at 0.1 ms: theta 0.3 rad +- 0.03 rad, omega 0 +- 50 rad/s
    task = make_task(25, [(0, 0.3, 0.03), (1, 0.0, 50.0)])
    sol = solve(task)
    check_level_solution(task, sol)
    assert sol.solver == "meet-in-the-middle" and sol.solve_s > 0
    assert sol.info["charges"] >= 1
    # no cheaper sequence among all single pulses (what an engineer would try by hand)
    for start in range(25):
        for stop in range(start + 1, 26):
            seq = [0] * start + [1] * (stop - start) + [0] * (25 - stop)
            if in_box(task, simulate(task, seq)):
                assert sol.objective <= sequence_cost(task, seq)[0] * (1 + 1e-12)
    # a stricter box needs more energy (thesis Figs 2.4/2.5)
    strict = make_task(25, [(0, 0.3, 0.003), (1, 0.0, 5.0)])
    sol2 = solve(strict)
    check_level_solution(strict, sol2)
    assert sol2.objective > sol.objective


def test_charge_limit_zero_from_off_only_holds_off():
    task = make_task(10, [(0, 0.0, 1e-3)], charge_limit=0)
    sol = solve(task)
    check_level_solution(task, sol)
    assert list(sol.levels) == [0] * 10
    far = make_task(10, [(0, 0.3, 0.03)], charge_limit=0)
    assert solve(far).status is Status.INFEASIBLE


def test_no_final_rows_and_single_step():
    sol = solve(make_task(7, [], objective="energy"))
    assert sol.status is Status.OPTIMAL and sol.objective == 0.0
    task = make_task(1, [(0, 0.0, 1.0)])
    sol = solve(task)
    check_level_solution(task, sol)
    assert brute.brute_force(task)[0] == sol.objective


@pytest.mark.parametrize("limit", [None, 0, 1])
def test_duplicate_points_are_merged_exactly(limit):
    """With no final rows every path of a half has the same (empty) contribution, so the
    merge keeps one per end level (and charge count): the optimum must not change."""
    task = make_task(7, [], graph=three_level_graph(), initial_level="mid",
                     objective="energy", charge_limit=limit)
    sol = solve(task)
    assert sol.info["unique"][0] <= 3 * (1 if limit is None else limit + 1)
    check_level_solution(task, sol)
    assert sol.objective == pytest.approx(brute.brute_force(task)[0], rel=1e-12)


# ====================================================== circuit tasks: thesis 3.3.4
def test_section_3_3_4_maximum_storage_voltage():
    task = seven_mode_task()
    t0 = time.perf_counter()
    sol = EnumerateBackend().solve(None, task, OPTS)  # the back end's dispatch
    dt = time.perf_counter() - t0
    print(f"\n3.3.4: {sol.objective:.6f} V in {dt:.3f} s, {sol.nodes:,} states expanded, "
          f"info {sol.info}")
    assert sol.status is Status.OPTIMAL and sol.info["certified"]
    assert sol.objective == pytest.approx(16.2386, abs=1e-4)
    mu = task.modes[task.mode_index("w3")].A[0, 0] * -2 + 1  # A[0,0] = (1 - mu)/2
    assert sol.objective == pytest.approx(10 * (1 + mu**3), rel=1e-12)
    seq = [int(m) for m in sol.levels]
    assert task.legal(seq)
    assert task.sequence_cost(seq)["charges"] == 1
    assert sum(task.modes[m].kind == "recover" for m in seq) >= 3
    assert_meets_box(task, seq)
    assert task.run(seq)[-1, 1] == pytest.approx(sol.objective, rel=1e-12)


@pytest.mark.parametrize("convention", ["quadratic", "drawn"])
def test_section_3_3_4_minimum_energy(convention):
    """Every sequence starts at (0 V, 0 V) and needs one charging from 0 V, which costs
    C Vs^2 in both conventions; one charging suffices (the task above), so the optimum
    is exactly C Vs^2 = 400 nJ."""
    task = seven_mode_task(objective="energy", charge_limit=None, convention=convention)
    t0 = time.perf_counter()
    sol = solve_circuit(task, OPTS)
    print(f"\n3.3.4 min energy ({convention}): {sol.objective * 1e9:.4f} nJ in "
          f"{time.perf_counter() - t0:.3f} s, {sol.nodes:,} states expanded")
    assert sol.status is Status.OPTIMAL
    C = float(task.capacitances[0])
    assert sol.objective == pytest.approx(C * task.supply**2, rel=1e-12)
    seq = [int(m) for m in sol.levels]
    assert task.sequence_cost(seq)["charges"] == 1
    assert_meets_box(task, seq)


# ============================================ circuit DP: the strengthened bounds (issue 13)
def two_load_variant(seed: int, steps: int, shrink: float) -> SwitchedTask:
    """``variant`` with a second Table 3.2 actuator on the storage node whose box is
    centred on the final signals of a random legal sequence, its tolerances scaled by
    ``shrink``: two loads, so two pairs of final signals for the joint test, and boxes
    tight enough that the joint test prunes."""
    task = variant(seed, steps)
    rng = np.random.default_rng(5000 + seed)
    succ, prev, seq = task.successors(), task.mode_index(task.initial_mode), []
    for _ in range(steps):
        prev = int(rng.choice(succ[prev]))
        seq.append(prev)
    a1 = task.loads[0]
    x0 = np.array([float(rng.uniform(-0.1, 0.1)), 0.0])
    probe = replace(a1, name="leg2", node=1, x0=x0, final=())
    probe_task = replace(task, loads=(a1, probe))
    s = probe_task.free_responses()[1] + probe_task.input_maps()[1] @ task.run(seq)[:, 1]
    tol = (np.abs(s) * 0.05 + np.array([2e-4, 2.0])) * shrink
    rows = tuple(FinalRow(i, float(s[i] + rng.uniform(-0.5, 0.5) * tol[i]), float(tol[i])) for i in range(2))
    return replace(task, loads=(a1, replace(probe, final=rows)), name=f"two_loads_{seed}")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), steps=st.integers(2, 4), shrink=st.sampled_from([1.0, 0.2, 0.02]),
       limit=st.sampled_from(["task", None, 0, 1, 2]))
def test_strengthened_dp_equals_brute_force_on_random_case_2_tasks(seed, steps, shrink, limit):
    """The joint final-box test and the dominance on closings never drop an optimum:
    random two-load circuit tasks (every objective, both conventions, charge limits)
    against the enumeration of every mode sequence."""
    task = two_load_variant(seed, steps, shrink)
    if limit != "task":
        task = replace(task, charge_limit=limit)
    best, _ = mode_tasks.brute_force(task)
    sol = solve_circuit(task, OPTS)
    if best is None:
        assert sol.status is Status.INFEASIBLE and sol.info["certified"]
    else:
        check_switched_solution(task, sol, best)


def test_joint_test_and_dominance_prune_and_keep_the_optimum():
    """On tight two-load boxes with two closings allowed the joint test removes states
    the per-signal test keeps and some states are dominated; every optimum is still the
    brute force's."""
    pruned = dominated = 0
    for seed in range(4):
        task = replace(two_load_variant(seed, 4, 0.05), charge_limit=2)
        best, _ = mode_tasks.brute_force(task)
        sol = solve_circuit(task, OPTS)
        if best is None:
            assert sol.status is Status.INFEASIBLE and sol.info["certified"]
        else:
            check_switched_solution(task, sol, best)
        pruned += sol.info["pruned_jointly"]
        dominated += sol.info["dominated"]
    assert pruned > 0 and dominated > 0


def test_the_joint_test_prunes_on_the_two_actuator_example():
    """two_actuators hot_start (14 steps, two loads, eq 3.12): certified with a count of
    expanded states the per-signal test alone needed 1.18 M for (docs/performance.md)."""
    from pzc import pipeline

    spec = pipeline.load(str(EXAMPLES / "two_actuators.pzs"))
    task = pipeline.switched_task(spec, pipeline.pick_task(spec, "hot_start"))
    sol = solve_circuit(task, OPTS)
    assert sol.status is Status.OPTIMAL and sol.info["certified"]
    assert sol.objective == pytest.approx(8.521350e-07, rel=1e-6)
    assert sol.info["pruned_jointly"] > 0
    assert sol.nodes < 200_000
    assert_meets_box(task, [int(m) for m in sol.levels])


@pytest.mark.slow
def test_section_3_3_4_with_two_closings_is_certified():
    """3.3.4 with `limit charges 2` (thesis eq 3.21 with two closings): the storage ends
    at 19.8941 V, proved by the exact DP within its default budgets (11.0 M expanded
    states with the incumbent of the 8192 beam, 25.4 M from the 128 beam's; refused
    before the joint test, at 30 M)."""
    task = seven_mode_task(charge_limit=2)
    sol = solve_circuit(task, OPTS)
    assert sol.status is Status.OPTIMAL and sol.info["certified"]
    assert sol.objective == pytest.approx(19.894102, abs=1e-5)
    seq = [int(m) for m in sol.levels]
    assert task.sequence_cost(seq)["charges"] == 2
    assert_meets_box(task, seq)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), steps=st.integers(2, 4), shrink=st.sampled_from([1.0, 0.2, 0.02]),
       limit=st.sampled_from(["task", None, 1]))
def test_probes_and_wider_beams_keep_the_optimum(seed, steps, shrink, limit):
    """The incumbent schedule (beams of growing width, an exact pass capped between two)
    with widths and a cap so small that probes hit the cap and wider beams run: the same
    optimum as brute force and as the default schedule, on random two-load Case-2 tasks."""
    import pzc.solvers.dp_circuit as dp

    task = two_load_variant(seed, steps, shrink)
    if limit != "task":
        task = replace(task, charge_limit=limit)
    best, _ = mode_tasks.brute_force(task)
    default = solve_circuit(task, OPTS)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(dp, "BEAM_WIDTHS", (1, 2, 4))
        mp.setattr(dp, "PROBE_STATES", 2)
        small = solve_circuit(task, OPTS)
    for sol in (default, small):
        if best is None:
            assert sol.status is Status.INFEASIBLE and sol.info["certified"]
        else:
            check_switched_solution(task, sol, best)


def test_a_probe_that_hits_its_cap_hands_over_to_a_wider_beam(monkeypatch):
    """A probe capped below what the exact pass keeps is abandoned (counted in
    ``probes``) and the search still certifies the brute-force optimum."""
    import pzc.solvers.dp_circuit as dp

    monkeypatch.setattr(dp, "BEAM_WIDTHS", (1, 2, 4))
    monkeypatch.setattr(dp, "PROBE_STATES", 1)
    probes = 0
    for seed in range(4):
        task = two_load_variant(seed, 4, 1.0)
        best, _ = mode_tasks.brute_force(task)
        sol = solve_circuit(task, OPTS)
        if best is None:
            assert sol.status is Status.INFEASIBLE and sol.info["certified"]
        else:
            check_switched_solution(task, sol, best)
        probes += sol.info["probes"]
    assert probes > 0


def two_actuators_minimum_energy(ms: str):
    """examples/two_actuators.pzs `too_short` (thesis 3.3.6's boxes, minimum supply energy
    drawn, no charge limit) at another horizon."""
    from pzc import pipeline

    text = (EXAMPLES / "two_actuators.pzs").read_text()
    start, end = text.index("task too_short"), text.index("task hot_start")
    block = text[start:end].replace("horizon  1 ms", f"horizon  {ms} ms")
    spec = pipeline.loads(text[:start] + block + text[end:], file="two_actuators.pzs")
    return pipeline.switched_task(spec, pipeline.pick_task(spec, "too_short"))


def test_two_actuators_minimum_energy_at_2_5_ms_is_certified():
    """3.3.6's boxes at 25 steps: the 128 beam's incumbent leaves the probe above its cap,
    the 1024 beam's is the optimum and the next probe proves it (refused before issue 13
    item 4's probes: over 1 M states at step 14)."""
    task = two_actuators_minimum_energy("2.5")
    sol = solve_circuit(task, OPTS)
    assert sol.status is Status.OPTIMAL and sol.info["certified"]
    assert sol.objective == pytest.approx(4.5397692e-07, rel=1e-6)
    assert sol.info["probes"] >= 1
    assert_meets_box(task, [int(m) for m in sol.levels])


@pytest.mark.slow
@pytest.mark.parametrize("ms,energy", [("2", 5.0067008e-07), ("3", 4.0e-07)])
def test_section_3_3_6_minimum_energy_is_certified(ms, energy):
    """Thesis 3.3.6 at 3 ms (30 steps; the issue 13 target): certified at 0.4 uJ = C Vs^2,
    the closing of the supply every sequence starts with (from 0 V, u(k-1) = 0), found
    by the 8192 beam; at 2 ms, 0.5007 uJ. Both were refused at the 1 M state budget."""
    task = two_actuators_minimum_energy(ms)
    sol = solve_circuit(task, OPTS)
    assert sol.status is Status.OPTIMAL and sol.info["certified"]
    assert sol.objective == pytest.approx(energy, rel=1e-6)
    assert sol.nodes <= 2_000_000
    assert_meets_box(task, [int(m) for m in sol.levels])


def test_predicted_work_is_the_count_the_budgets_count():
    """auto's prediction (pzc.solvers.choose): the meet in the middle's larger half exactly
    (80 on-off steps: 2^40, the number its refusal names; 20 steps: 1,024), and for the
    circuit DP an upper bound of the children it generates, never below what it expands."""
    from pzc.solvers.choose import predicted_work

    huge, small = make_task(80, [(0, 0.3, 0.03)]), make_task(20, [(0, 0.3, 0.03)])
    assert predicted_work(huge, 10**6).amount == 2**40 and not predicted_work(huge, 10**6).small
    assert predicted_work(small, 10**6).amount == 1024 and predicted_work(small, 10**6).small
    for seed in range(4):
        task = variant(seed, 4)
        sol = solve_circuit(task, OPTS)
        w = predicted_work(task, 10**6)
        assert w.unit == "DP children (bound)" and w.small and sol.nodes <= w.amount
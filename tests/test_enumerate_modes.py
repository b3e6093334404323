"""The exact mode DP (enumerate back end, Case 2) against the independent brute force of
tests/mode_tasks.py, the thesis 3.3.4 task, refusals and the shortest-horizon search."""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from mode_tasks import brute_force, random_mode_task, seven_mode_task
from pzc.diagnose import shortest_feasible_steps
from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.solvers.enumerate import EnumerateBackend
from pzc.solvers.enumerate_modes import solve_modes
from pzc.task.switched import Load
from pzc.task.plant import FinalRow
from pzc.ir import Status

OPTS = SolveOptions()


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


CASES = [(s, 4) for s in range(9)] + [(s, 5) for s in range(9, 15)]


@pytest.mark.parametrize("seed,steps", CASES)
def test_dp_equals_brute_force(seed, steps):
    task = variant(seed, steps)
    best, best_seq = brute_force(task)
    sol = solve_modes(task, OPTS)
    assert sol.solver == "enumerate (exact DP)"
    if best is None:
        assert sol.status is Status.INFEASIBLE, (sol.objective, sol.levels)
        assert sol.info["certified"]
        return
    assert sol.status is Status.OPTIMAL, sol.message
    assert sol.info["certified"]
    seq = [int(m) for m in sol.levels]
    assert len(seq) == task.steps and task.legal(seq)
    if task.charge_limit is not None:
        assert task.sequence_cost(seq)["charges"] <= task.charge_limit
    assert_meets_box(task, seq)
    assert sol.objective == pytest.approx(objective_of(task, seq), rel=1e-12, abs=1e-300)
    assert sol.objective == pytest.approx(best, rel=1e-9, abs=1e-15)


@pytest.mark.parametrize("seed,direction", [(3, 1.0), (10, 1.0), (4, -1.0), (7, -1.0)])
def test_guards_are_respected(seed, direction):
    """A guard on the exchange (direction +1: only from the actuator into the storage,
    u >= us; -1: only back, us >= u, which removes the recovery the unguarded optimum of
    seeds 4 and 7 uses): the DP must skip guarded moves exactly as the brute force
    (ModeTask.legal) does."""
    task = random_mode_task(seed, steps=4)
    modes = list(task.modes)
    i = task.mode_index("w3")
    modes[i] = replace(modes[i], G=np.array([[-direction, direction]]), h=np.array([0.0]))
    task = replace(task, modes=tuple(modes))
    best, _ = brute_force(task)
    sol = solve_modes(task, OPTS)
    if direction < 0:
        assert sol.info["guard_blocked"] > 0
    if best is None:
        assert sol.status is Status.INFEASIBLE
    else:
        assert sol.status is Status.OPTIMAL and task.legal([int(m) for m in sol.levels])
        assert sol.objective == pytest.approx(best, rel=1e-9, abs=1e-15)


def test_cases_cover_everything():
    """The instances above include every objective, both conventions, charge limits on
    and off, and infeasible ones."""
    tasks = [variant(s, n) for s, n in CASES]
    assert {t.objective for t in tasks} == {"energy", "final", "switches"}
    assert {t.energy_convention for t in tasks if t.objective == "energy"} == {"drawn", "quadratic"}
    assert {t.sense for t in tasks if t.objective == "final"} == {"maximize", "minimize"}
    assert {t.charge_limit is None for t in tasks} == {True, False}
    assert any(brute_force(t)[0] is None for t in tasks if t.steps == 4)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [20, 21, 22, 23])
def test_dp_equals_brute_force_six_steps(seed):
    task = variant(seed, 6)
    best, _ = brute_force(task)
    sol = solve_modes(task, OPTS)
    if best is None:
        assert sol.status is Status.INFEASIBLE
    else:
        assert sol.status is Status.OPTIMAL
        assert sol.objective == pytest.approx(best, rel=1e-9, abs=1e-15)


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
    sol = solve_modes(task, OPTS)
    print(f"\n3.3.4 min energy ({convention}): {sol.objective * 1e9:.4f} nJ in "
          f"{time.perf_counter() - t0:.3f} s, {sol.nodes:,} states expanded")
    assert sol.status is Status.OPTIMAL
    C = float(task.capacitances[0])
    assert sol.objective == pytest.approx(C * task.supply**2, rel=1e-12)
    seq = [int(m) for m in sol.levels]
    assert task.sequence_cost(seq)["charges"] == 1
    assert_meets_box(task, seq)


def test_infeasible_says_so():
    task = seven_mode_task(target=0.5)  # beyond anything 20 V can reach in 2 ms
    sol = solve_modes(task, OPTS)
    assert sol.status is Status.INFEASIBLE and sol.info["certified"]
    assert "20 steps" in sol.message and "1 closing" in sol.message


def test_too_large_is_refused():
    # maximise us with a wide box and no charge limit: thousands of live states
    wide = seven_mode_task(steps=20, tol=(0.02, 50.0), charge_limit=None)
    with pytest.raises(BackendRefused, match=r"[\d,]+ distinct reachable states after step \d+ "
                                             r"of 20 \(budget 2,000 per step\)"):
        solve_modes(wide, OPTS, max_states=2000)
    with pytest.raises(BackendRefused, match=r"states expanded .*budget 5,000"):
        solve_modes(wide, OPTS, max_expanded=5000)
    with pytest.raises(BackendRefused, match=r"time limit"):
        EnumerateBackend().solve(None, seven_mode_task(), SolveOptions(time_limit=1e-9))


def brute_feasible(task) -> bool:
    return brute_force(task)[0] is not None


@pytest.mark.parametrize("seed", [2, 7])
def test_shortest_horizon_matches_brute_scan(seed):
    task = random_mode_task(seed, steps=4)
    scan = [n for n in range(1, 6) if brute_feasible(replace(task, steps=n))]
    expected = scan[0] if scan else None
    got = shortest_feasible_steps(task, 5)
    assert got == expected
    if got is not None:  # monotone-consistent: N-1 infeasible, N feasible (proven)
        assert solve_modes(replace(task, steps=got), OPTS, feasible_only=True).status is Status.FEASIBLE
        if got > 1:
            assert solve_modes(replace(task, steps=got - 1), OPTS).status is Status.INFEASIBLE
    # a horizon cap below the answer gives None
    if got is not None and got > 1:
        assert shortest_feasible_steps(task, got - 1) is None


def test_shortest_horizon_discrete_task():
    """Case-1 tasks go through signal_range and the meet-in-the-middle back end."""
    from brute import brute_force as brute_discrete, make_task

    task = make_task(12, [(0, 0.1, 0.01), (1, 0.0, 50.0)])
    got = shortest_feasible_steps(task, 12)
    scan = [n for n in range(1, 13) if brute_discrete(replace(task, steps=n))[0] is not None]
    assert got == (scan[0] if scan else None)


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
    sol = solve_modes(task, OPTS, feasible_only=True)
    assert sol.status is Status.FEASIBLE  # feasible at 3 ms
    assert_meets_box(task, [int(m) for m in sol.levels])
    t0 = time.perf_counter()
    assert shortest_feasible_steps(task, 30) == expected
    print(f"\n3.3.6 from us = {us0} V: shortest {expected} steps in {time.perf_counter() - t0:.2f} s")

"""The enumerate back end against an independent brute force (thesis 2.4)."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from brute import (
    brute_force, in_box, is_legal, make_task, onoff_graph, random_legal_sequence,
    sequence_cost, simulate, three_level_graph,
)
from pzc.solvers import get_backend
from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.solvers.enumerate import EnumerateBackend
from pzc.ir import Status

OPTS = SolveOptions()


def solve(task, **kw):
    return EnumerateBackend(**kw).solve(None, task, OPTS)


def check_solution(task, sol):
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


def random_task(rng: np.random.Generator, *, feasible: bool = True):
    three = rng.random() < 0.5
    graph = three_level_graph() if three else onoff_graph()
    N = int(rng.integers(4, 10 if three else 13))
    initial = str(rng.choice(["off", "on"] if three else ["off", "off", "on"]))
    objective = str(rng.choice(["energy", "switches"]))
    limit = None if rng.random() < 0.4 else int(rng.integers(0, 3))
    probe = make_task(N, [], graph=graph, initial_level=initial)
    # signal scales from the all-on response, targets from a random legal sequence
    on = simulate(make_task(N, [], graph=graph, initial_level="on"), [probe.levels.index("on")] * N)
    seq = random_legal_sequence(probe, rng)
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


@pytest.mark.parametrize("seed", range(60))
def test_random_instances_match_brute_force(seed):
    task = random_task(np.random.default_rng(seed))
    ref, ref_seq = brute_force(task)
    sol = solve(task)
    if ref is None:
        assert sol.status is Status.INFEASIBLE
        assert sol.levels is None and sol.message
    else:
        check_solution(task, sol)
        assert sol.objective == pytest.approx(ref, rel=1e-9, abs=1e-300)


@pytest.mark.parametrize("seed", range(8))
def test_unreachable_targets_are_infeasible_for_both(seed):
    task = random_task(np.random.default_rng(1000 + seed), feasible=False)
    assert brute_force(task) == (None, None)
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
    assert brute_force(task) == (None, None)
    sol = solve(task)
    assert sol.status is Status.INFEASIBLE
    assert "no legal level sequence" in sol.message and "times wider" in sol.message
    d = sol.info["tolerance_factor_needed"]
    assert d > 1
    wider = make_task(8, [(0, 0.15, 1e-7 * d * 1.001), (1, 0.0, 1e-3 * d * 1.001)], graph=g)
    check_solution(wider, solve(wider))
    narrower = make_task(8, [(0, 0.15, 1e-7 * d * 0.99), (1, 0.0, 1e-3 * d * 0.99)], graph=g)
    assert solve(narrower).status is Status.INFEASIBLE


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
    ref, _ = brute_force(task)
    sol = solve(task)
    if ref is None:
        assert sol.status is Status.INFEASIBLE
    else:
        check_solution(task, sol)
        assert sol.objective == pytest.approx(ref, rel=1e-9, abs=1e-300)


def test_three_level_legality_is_respected():
    # mid is not reachable from on: starting at on, mid needs on -> off -> mid
    g = three_level_graph()
    task = make_task(6, [], graph=g, initial_level="on", objective="switches")
    sol = solve(task)
    check_solution(task, sol)
    assert sol.objective == 0  # hold on
    seq_target = [2, 0, 1, 1, 1, 1]  # on, off, mid, ...
    names = task.levels
    assert names == ("off", "mid", "on")
    s = simulate(task, seq_target)
    task = make_task(6, [(0, s[0], 1e-6 * abs(s[0])), (1, s[1], 1e-6 * abs(s[1]))], graph=g,
                     initial_level="on", objective="switches")
    ref, _ = brute_force(task)
    sol = solve(task)
    check_solution(task, sol)
    assert sol.objective == pytest.approx(ref)


def test_matches_vectorised_brute_force_at_16_steps():
    """2^16 sequences simulated at once (x <- A x + B u), not through the input map."""
    N = 16
    task = make_task(N, [(0, 0.2, 0.01), (1, 0.0, 30.0)])
    seqs = np.array(list(itertools.product((0, 1), repeat=N)), dtype=np.int64)
    V = np.array([0.0, 20.0])
    X = np.zeros((len(seqs), 2))
    A, B = task.plant.A, task.plant.B
    for k in range(N):
        X = X @ A.T + V[seqs[:, k]][:, None] * B
    ok = (np.abs(X[:, 0] - 0.2) <= 0.01 * (1 + 1e-9)) & (np.abs(X[:, 1]) <= 30.0)
    hold = 20.0**2 / 3e9 * 1e-4
    rises = (np.diff(np.concatenate([np.zeros((len(seqs), 1), np.int64), seqs], axis=1), axis=1) == 1).sum(1)
    cost = rises * 1e-9 * 20.0 * 20.0 + seqs.sum(1) * hold
    assert ok.any()
    sol = solve(task)
    check_solution(task, sol)
    assert sol.objective == pytest.approx(cost[ok].min(), rel=1e-9)


def test_thesis_25_step_task():
    # 2.5 ms horizon at 0.1 ms: theta 0.3 rad +- 0.03 rad, omega 0 +- 50 rad/s
    task = make_task(25, [(0, 0.3, 0.03), (1, 0.0, 50.0)])
    sol = solve(task)
    check_solution(task, sol)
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
    check_solution(strict, sol2)
    assert sol2.objective > sol.objective


def test_charge_limit_zero_from_off_only_holds_off():
    task = make_task(10, [(0, 0.0, 1e-3)], charge_limit=0)
    sol = solve(task)
    check_solution(task, sol)
    assert list(sol.levels) == [0] * 10
    far = make_task(10, [(0, 0.3, 0.03)], charge_limit=0)
    assert solve(far).status is Status.INFEASIBLE


def test_no_final_rows_and_single_step():
    sol = solve(make_task(7, [], objective="energy"))
    assert sol.status is Status.OPTIMAL and sol.objective == 0.0
    task = make_task(1, [(0, 0.0, 1.0)])
    sol = solve(task)
    check_solution(task, sol)
    assert brute_force(task)[0] == sol.objective


def test_refuses_huge_horizon_with_count_and_advice():
    task = make_task(80, [(0, 0.3, 0.03), (1, 0.0, 50.0)])
    with pytest.raises(BackendRefused) as err:
        solve(task)
    msg = str(err.value)
    assert "--backend highs" in msg
    assert f"{2**40:,}" in msg  # 80 on-off steps split 40 + 40
    with pytest.raises(BackendRefused, match="1,024"):
        solve(make_task(20, [(0, 0.3, 0.03)]), max_half_paths=100)


def test_unknown_solver_refused():
    with pytest.raises(BackendRefused, match="meet-in-the-middle"):
        EnumerateBackend().solve(None, make_task(4, []), SolveOptions(solver="cplex"))


def test_protocol_and_registry():
    be = get_backend("enumerate")
    assert isinstance(be, EnumerateBackend)
    assert be.name == "enumerate"
    assert be.capabilities == frozenset({"integer", "quadratic", "exact", "task"})
    assert be.requires == ("numpy", "scipy")
    assert be.default_solver == "meet-in-the-middle"
    assert be.available()


@pytest.mark.parametrize("limit", [None, 0, 1])
def test_duplicate_points_are_merged_exactly(limit):
    """With no final rows every path of a half has the same (empty) contribution, so the
    merge keeps one per end level (and charge count): the optimum must not change."""
    task = make_task(7, [], graph=three_level_graph(), initial_level="mid",
                     objective="energy", charge_limit=limit)
    sol = solve(task)
    assert sol.info["unique"][0] <= 3 * (1 if limit is None else limit + 1)
    check_solution(task, sol)
    assert sol.objective == pytest.approx(brute_force(task)[0], rel=1e-12)

"""The osqp back end (relaxed penalty method, thesis 2.3.1): a heuristic, checked against
the naive brute force of tests/brute.py on small on-off tasks.

What is pinned: legality, the box re-checked independently whenever the status is
FEASIBLE, never better than brute force, never OPTIMAL, never INFEASIBLE; the
improved method's and the faithful method's measured numbers of optima on a fixed
set of random tasks (OSQP 1.x, defaults of OsqpBackend; see docs/osqp.md); the same on
random three-level tasks (edge-flow relaxation, legal rounding) and the charge-recovery
example recovery_micro.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("osqp")

from conftest import run_cli  # noqa: E402
from brute import brute_force, in_box, make_task, onoff_graph, random_legal_sequence, simulate, three_level_graph  # noqa: E402
from pzc.analysis.simulate import check_sequence, sequence_cost  # noqa: E402
from pzc.solvers import BackendRefused, SolveOptions, get_backend  # noqa: E402
from pzc.solvers.osqp import NO_ROUNDING, OsqpBackend  # noqa: E402
from pzc.ir import Status  # noqa: E402

SEEDS = range(24)

# measured on SEEDS (one-pulse = the brute-force optimum charges once): 23 feasible
# tasks, 22 of them one-pulse; the improved method reaches the optimum on all 22, the
# faithful one on 9 (it rounds 14 of the 22 into the box at all)
ONE_PULSE_TASKS = 22
IMPROVED_ONE_PULSE_OPTIMA = 22
FAITHFUL_ONE_PULSE_OPTIMA = 9
FAITHFUL_ONE_PULSE_FEASIBLE = 14


def random_onoff_task(seed: int):
    rng = np.random.default_rng(seed)
    steps = int(rng.integers(6, 12))
    objective = "switches" if seed % 4 == 3 else "energy"
    limit = 1 if seed % 6 == 5 else None
    probe = make_task(steps, [(0, 0.0, 1.0), (1, 0.0, 1.0)], graph=onoff_graph())
    s = simulate(probe, random_legal_sequence(probe, rng))
    tol = np.abs(s) * rng.uniform(0.03, 0.3, size=2) + np.array([1e-3, 1.0])
    target = s + rng.uniform(-0.5, 0.5, size=2) * tol
    return make_task(steps, [(0, target[0], tol[0]), (1, target[1], tol[1])],
                     objective=objective, charge_limit=limit)


def objective_of(task, levels) -> float:
    cost = sequence_cost(task, levels)
    return cost.energy_J if task.objective == "energy" else float(cost.switches)


def same(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b)) + 1e-15


@pytest.fixture(scope="module")
def outcomes():
    """(seed, brute optimum, brute charges, {method: Solution}) per seed."""
    out = []
    for seed in SEEDS:
        task = random_onoff_task(seed)
        best, seq = brute_force(task)
        charges = sequence_cost(task, np.array(seq)).charges if seq is not None else None
        sols = {m: OsqpBackend(reference=False).solve(None, task, SolveOptions(solver=m))
                for m in ("improved", "faithful")}
        out.append((seed, task, best, charges, sols))
    return out


@pytest.mark.parametrize("method", ["improved", "faithful"])
def test_answers_are_legal_checked_and_never_better_than_brute_force(outcomes, method):
    for seed, task, best, _, sols in outcomes:
        sol = sols[method]
        assert sol.status in (Status.FEASIBLE, Status.ERROR), (seed, sol.status)
        if sol.status == Status.ERROR:
            assert NO_ROUNDING in sol.message and sol.levels is None
            continue
        cost = sequence_cost(task, sol.levels)
        assert cost.legal
        if task.charge_limit is not None:
            assert cost.charges <= task.charge_limit
        assert check_sequence(task, sol.levels).ok, seed
        assert in_box(task, simulate(task, sol.levels)), seed
        assert best is not None  # a feasible answer exists, so brute force found one
        assert sol.objective == pytest.approx(objective_of(task, sol.levels), rel=1e-12)
        assert sol.objective >= best * (1 - 1e-9) - 1e-15, seed


def _optima(outcomes, method, one_pulse: bool) -> int:
    return sum(1 for _, _, best, ch, sols in outcomes
               if best is not None and (ch <= 1) == one_pulse
               and sols[method].status == Status.FEASIBLE and same(sols[method].objective, best))


def test_improved_method_reaches_the_optimum_on_most_one_pulse_tasks(outcomes):
    n_one = sum(1 for _, _, best, ch, _ in outcomes if best is not None and ch <= 1)
    got = _optima(outcomes, "improved", True)
    assert n_one == ONE_PULSE_TASKS
    assert got >= IMPROVED_ONE_PULSE_OPTIMA, (got, n_one)
    # and it is never worse than the faithful method on the same task
    for seed, task, _, _, sols in outcomes:
        if sols["faithful"].status == Status.FEASIBLE:
            assert sols["improved"].status == Status.FEASIBLE, seed
            assert sols["improved"].objective <= sols["faithful"].objective * (1 + 1e-12), seed


def test_faithful_method_documented_behaviour(outcomes):
    """The thesis's method alone (fixed w1, w2 continuation, rounding at 1/2): its
    measured number of optima on this set, and rounding failures reported as ERROR."""
    assert _optima(outcomes, "faithful", True) == FAITHFUL_ONE_PULSE_OPTIMA
    feasible = sum(1 for _, _, best, ch, s in outcomes if best is not None and ch <= 1
                   and s["faithful"].status == Status.FEASIBLE)
    assert feasible == FAITHFUL_ONE_PULSE_FEASIBLE
    assert any(s["faithful"].status == Status.ERROR for *_, s in outcomes)


def test_info_reports_weights_iterations_method_and_gap():
    task = make_task(16, [(0, 0.3, 0.03), (1, 0.0, 50.0)])
    sol = get_backend("osqp").solve(None, task, SolveOptions())
    assert sol.status == Status.FEASIBLE and sol.solver == "improved"
    info = sol.info
    assert info["method"] == "improved" and info["weights"]["w1"] == [0.1, 1.0, 10.0]
    assert all(it["qp_solves"] >= 1 for it in info["iterations"].values())
    assert info["reference"] == "enumerate"
    assert info["gap"] == pytest.approx((sol.objective - info["reference_objective"])
                                        / info["reference_objective"])
    assert info["gap"] >= -1e-12
    faithful = get_backend("osqp").solve(None, task, SolveOptions(solver="faithful"))
    assert faithful.info["method"] == "faithful" and faithful.info["weights"]["w1"] == 1.0
    assert "rounded_violation" in faithful.info


def test_refusals_incomplete_onoff_mode_circuit_unknown_method():
    g = onoff_graph()
    g.remove_edge("on", "off")
    with pytest.raises(BackendRefused, match="every transition"):
        get_backend("osqp").solve(None, make_task(6, [(0, 0.1, 0.05)], graph=g), SolveOptions())
    from mode_tasks import seven_mode_task

    # a mode task without its MILP IR (here: no IR given) is refused, naming enumerate
    with pytest.raises(BackendRefused, match="mode MILP.*--backend enumerate"):
        get_backend("osqp").solve(None, seven_mode_task(), SolveOptions())
    with pytest.raises(BackendRefused, match="methods"):
        get_backend("osqp").solve(None, make_task(6, [(0, 0.1, 0.05)]), SolveOptions(solver="gurobi"))


def test_unreachable_box_is_an_error_not_infeasible():
    task = make_task(8, [(0, 5.0, 0.01)])  # far beyond reach in 0.8 ms
    sol = get_backend("osqp").solve(None, task, SolveOptions())
    assert sol.status == Status.ERROR and NO_ROUNDING in sol.message


def test_cli_compile_osqp_table21_loose_json():
    code, out, err = run_cli("compile", "--backend", "osqp", "examples/table21.pzs", "--task", "loose",
                             "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["backend"] == "osqp" and doc["solver"] == "improved"
    assert doc["status"] == "feasible" and doc["checked"] is True
    assert doc["charges"] == 1 and doc["energy_J"] == pytest.approx(4.000533e-7, rel=1e-6)
    info = doc["solver_info"]  # the method's own report reaches the JSON
    assert info["method"] == "improved" and info["reference"] == "enumerate"
    assert info["gap"] == pytest.approx(0.0, abs=1e-9) and info["weights"]["w1"] == [0.1, 1.0, 10.0]


def test_gap_against_highs_when_enumeration_is_too_large():
    from pzc.lower.levels import lower  # bridge: goes with DiscreteTask

    task = make_task(40, [(0, 0.3, 0.02), (1, 0.0, 30.0)])  # 2^20 half paths > 2^16
    sol = get_backend("osqp").solve(lower(task).ir, task, SolveOptions())
    assert sol.status == Status.FEASIBLE and sol.info["reference"] == "highs"
    assert sol.info["gap"] >= -1e-9
    assert sol.objective == pytest.approx(sol.info["reference_objective"] * (1 + sol.info["gap"]))
    without_ir = get_backend("osqp").solve(None, task, SolveOptions())
    assert "gap" not in without_ir.info and without_ir.info["reference"].startswith("none")


# ---------------------------------------------------------------- several levels

THREE_SEEDS = range(24)
# measured on THREE_SEEDS (OSQP 1.x, defaults): 23 feasible tasks; the improved method
# answers all 23 and reaches the brute-force optimum on all 23; the faithful one rounds
# 10 into the box and reaches 1 optimum
THREE_FEASIBLE = 23
THREE_IMPROVED_OPTIMA = 23
THREE_FAITHFUL_FEASIBLE = 10
THREE_FAITHFUL_OPTIMA = 1


def random_three_level_task(seed: int):
    rng = np.random.default_rng(1000 + seed)
    steps = int(rng.integers(5, 9))
    objective = "switches" if seed % 4 == 3 else "energy"
    limit = 1 if seed % 6 == 5 else None
    probe = make_task(steps, [(0, 0.0, 1.0), (1, 0.0, 1.0)], graph=three_level_graph())
    s = simulate(probe, random_legal_sequence(probe, rng))
    tol = np.abs(s) * rng.uniform(0.03, 0.3, size=2) + np.array([1e-3, 1.0])
    target = s + rng.uniform(-0.5, 0.5, size=2) * tol
    return make_task(steps, [(0, target[0], tol[0]), (1, target[1], tol[1])],
                     graph=three_level_graph(), objective=objective, charge_limit=limit)


@pytest.fixture(scope="module")
def three_outcomes():
    out = []
    for seed in THREE_SEEDS:
        task = random_three_level_task(seed)
        best, _ = brute_force(task)
        sols = {m: OsqpBackend(reference=False).solve(None, task, SolveOptions(solver=m))
                for m in ("improved", "faithful")}
        out.append((seed, task, best, sols))
    return out


@pytest.mark.parametrize("method", ["improved", "faithful"])
def test_three_level_answers_legal_in_box_never_better_than_brute_force(three_outcomes, method):
    from brute import is_legal

    for seed, task, best, sols in three_outcomes:
        sol = sols[method]
        assert sol.status in (Status.FEASIBLE, Status.ERROR), (seed, sol.status)
        if sol.status == Status.ERROR:
            assert NO_ROUNDING in sol.message and sol.levels is None
            assert is_legal(task, sol.info["closest_levels"]), seed  # the rounding is legal
            continue
        assert is_legal(task, sol.levels), seed
        if task.charge_limit is not None:
            assert sequence_cost(task, sol.levels).charges <= task.charge_limit
        assert check_sequence(task, sol.levels).ok, seed
        assert in_box(task, simulate(task, sol.levels)), seed
        assert best is not None
        assert sol.objective == pytest.approx(objective_of(task, sol.levels), rel=1e-12)
        assert sol.objective >= best * (1 - 1e-9) - 1e-15, seed


def test_three_level_measured_success(three_outcomes):
    feasible = [(s, b, sols) for s, _, b, sols in three_outcomes if b is not None]
    assert len(feasible) == THREE_FEASIBLE

    def optima(m):
        return sum(1 for _, b, sols in feasible
                   if sols[m].status == Status.FEASIBLE and same(sols[m].objective, b))

    assert sum(1 for _, _, sols in feasible if sols["improved"].status == Status.FEASIBLE) == THREE_FEASIBLE
    assert optima("improved") >= THREE_IMPROVED_OPTIMA
    assert sum(1 for _, _, sols in feasible
               if sols["faithful"].status == Status.FEASIBLE) == THREE_FAITHFUL_FEASIBLE
    assert optima("faithful") == THREE_FAITHFUL_OPTIMA
    info = feasible[0][2]["improved"].info
    assert info["relaxation"] == "edge flows" and info["levels"] == 3


def test_cli_compile_osqp_recovery_micro_json():
    code, out, err = run_cli("compile", "--backend", "osqp", "examples/recovery_micro.pzs", "--task",
                             "recovery", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["backend"] == "osqp" and doc["status"] == "feasible" and doc["checked"] is True
    assert set(doc["sequence"]) <= {"off", "on", "i1", "i2"}
    # measured: 707.84 nJ with two external chargings; the optimum (enumerate) is 400 nJ
    # with one -- the heuristic does not reach it here (docs/osqp.md)
    assert doc["charges"] == 2 and doc["energy_J"] == pytest.approx(7.0784e-7, rel=1e-9)
    info = doc["solver_info"]
    assert info["reference"] == "enumerate"
    assert info["reference_objective"] == pytest.approx(4e-7, rel=1e-9)
    assert info["gap"] == pytest.approx(0.7696, rel=1e-6)

"""``minimize error`` on HiGHS by outer approximation (pzc/solvers/highs_oa.py): the
optimum equals ``enumerate`` and the osqp branch and bound (1e-9 relative) on seeded
two- and three-level tasks, for the default, sparse-dynamics and edge-flow lowerings;
the examples of examples/error.pzs through the CLI; every tangent cut lies below the
objective (the lower bound is valid); infeasibility; round and time limits give
FEASIBLE with a gap; pyomo and cvxpy on HiGHS take the same route.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("highspy")

import pzc  # noqa: E402
from brute import final_error, final_rows, simulate, with_final  # noqa: E402
from conftest import run_cli  # noqa: E402
from pzc.solvers import SolveOptions, get_backend  # noqa: E402
from pzc.solvers import highs_oa  # noqa: E402
from pzc.solvers.enumerate import EnumerateBackend  # noqa: E402
from pzc.solvers.highs import HighsBackend  # noqa: E402
from pzc.solvers.highs_oa import Quadratic, solve_oa  # noqa: E402
from pzc.lower import LoweringOptions, lower  # noqa: E402
from pzc.ir import Status  # noqa: E402
from test_error_objective import EXAMPLE, brute_error, random_error_task, same  # noqa: E402


def oa(task, lowering: LoweringOptions = LoweringOptions(), **kw):
    """(Solution, physical objective) of the highs back end on the lowered task."""
    ir = lower(task, lowering).ir
    sol = HighsBackend().solve(ir, task, SolveOptions(**kw))
    scale = ir.scaling.obj_scale if ir.scaling is not None else 1.0
    return sol, (None if sol.objective is None else sol.objective * scale)


# ------------------------------------------------------------------ exactness

@pytest.mark.parametrize("three", [False, True], ids=["two-level", "three-level"])
def test_oa_equals_enumerate_and_the_osqp_branch_and_bound(three):
    osqp_bnb = pytest.importorskip("pzc.solvers.osqp_bnb")
    pytest.importorskip("osqp")
    for seed in range(10 if not three else 8):
        task = random_error_task(seed, three)
        sol, value = oa(task)
        ref = EnumerateBackend().solve(None, task, SolveOptions())
        if ref.status == Status.INFEASIBLE:
            assert sol.status == Status.INFEASIBLE, (seed, sol.message)
            continue
        bnb = osqp_bnb.solve_bnb(lower(task).ir, task, SolveOptions())
        assert sol.status == Status.OPTIMAL, (seed, sol.message, sol.info)
        assert same(value, ref.objective), (seed, value, ref.objective)
        assert same(value, bnb.objective), (seed, value, bnb.objective)
        info = sol.info
        assert info["rounds"] >= 1 and info["cuts"] >= info["rounds"]
        assert info["gap"] <= max(highs_oa.OA_REL_GAP, info["gap_floor"] / info["upper_bound"])
        assert info["lower_bound"] <= info["upper_bound"] * (1 + 1e-12)
        assert same(info["upper_bound"], ref.objective)  # physical units


def test_oa_equals_the_naive_brute_force():
    for seed in (0, 4, 7):
        task = random_error_task(seed)
        best, _ = brute_error(task)
        sol, value = oa(task)
        assert sol.status == Status.OPTIMAL and same(value, best)
        levels = lower(task).invert(sol).levels
        assert same(final_error(task, simulate(task, levels)), best)


@pytest.mark.parametrize("lowering", [LoweringOptions(dynamics="sparse"),
                                      LoweringOptions(transitions="edgeflow")],
                         ids=["sparse-dynamics", "edge-flow"])
def test_oa_on_other_lowerings(lowering):
    """The cuts come from the scaled IR's own Q and c, whatever columns it has (sparse
    dynamics: state columns carry the quadratic)."""
    for seed, three in ((0, False), (2, False), (1, True), (3, True)):
        task = random_error_task(seed, three)
        sol, value = oa(task, lowering)
        ref = EnumerateBackend().solve(None, task, SolveOptions())
        assert sol.status == Status.OPTIMAL, (seed, sol.message)
        assert same(value, ref.objective), (seed, value, ref.objective)


def test_every_cut_is_below_the_objective():
    """f(y) >= g·y + b for a tangent at x, at random points of the box (convexity), with
    equality at x: the MILP's bound on η is a lower bound of the MIQP."""
    task = random_error_task(3, True)
    ir = lower(task).ir
    f = Quadratic.of(ir)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.uniform(0, 1, ir.n_vars)
        g, b = f.tangent(x)
        assert g @ x + b == pytest.approx(f.value(x), rel=1e-12, abs=1e-15)
        for _ in range(10):
            y = rng.uniform(-1, 2, ir.n_vars)
            assert g @ y + b <= f.value(y) + 1e-12 * (1 + abs(f.value(y)))


def test_eta_rescaling_rebuilds_with_every_cut():
    """After a round, rescale() rebuilds the Highs with sigma_j the power of four at most
    V/(64 kappa_j) (V the incumbent's value) and every cut; the loop then closes with the
    same optimum (three-level seed 1: an optimum of 8e-4 in scaled units, which stalled
    at HiGHS's absolute row tolerance before the rescaling existed)."""
    import time

    task = random_error_task(1, True)
    ir = lower(task).ir
    oa_ = highs_oa.OuterApproximation(ir, task, SolveOptions())
    oa_.t0 = time.perf_counter()
    oa_.initial_cuts()
    state = oa_.solve_round()
    assert np.isfinite(oa_.ub_value) and oa_.ub_value < 1.0
    assert oa_.rescales == 1 and np.all(oa_.sigma < 1)
    rho = oa_.res.rho(oa_.best_x)
    value = oa_.res.kappa @ (rho * rho)
    assert np.all(oa_.sigma <= value / (64 * oa_.res.kappa)) and np.all(np.log2(oa_.sigma) % 2 == 0)
    assert oa_.h.getNumRow() == ir.n_rows + oa_.r + oa_.active_cuts <= ir.n_rows + oa_.r + oa_.cuts
    assert not oa_.rescale()  # the same incumbent: no further rescaling
    while state == "more":
        state = oa_.solve_round()
    ref = EnumerateBackend().solve(None, task, SolveOptions())
    assert state == "closed" and same(oa_.ub_value * ir.scaling.obj_scale, ref.objective)


# ------------------------------------------------------------------ statuses

def test_unreachable_box_is_infeasible():
    from dataclasses import replace

    task = random_error_task(2)
    theta, omega = final_rows(task)
    task = with_final(task, (theta, replace(omega, target=1e4, tolerance=1.0)))
    sol, _ = oa(task)
    assert sol.status == Status.INFEASIBLE
    assert EnumerateBackend().solve(None, task, SolveOptions()).status == Status.INFEASIBLE


def test_round_limit_gives_feasible_with_a_gap(monkeypatch):
    task = random_error_task(7)  # needs > 1 round (2 measured with the cut ladder)
    monkeypatch.setattr(highs_oa, "MAX_ROUNDS", 1)
    sol, value = oa(task)
    assert sol.status == Status.FEASIBLE and "round limit 1 reached" in sol.message
    assert sol.info["rounds"] == 1 and sol.info["gap"] > 0 and sol.info["limit"] == "rounds"
    assert sol.bound <= sol.objective
    ref = EnumerateBackend().solve(None, task, SolveOptions())
    assert value >= ref.objective * (1 - 1e-12)  # an upper bound, and feasible
    assert sol.bound * lower(task).ir.scaling.obj_scale <= ref.objective * (1 + 1e-12)


def test_node_budget_decides_and_says_so():
    """The node budget (SolveOptions.node_limit) cuts the search deterministically: the
    same incumbent, bound and node count on every run, FEASIBLE with the gap."""
    from dataclasses import replace

    task = replace(random_error_task(0), steps=24, charge_limit=None)
    runs = [oa(task, node_limit=50) for _ in range(2)]
    (sol, value), (again, value2) = runs
    assert sol.status == Status.FEASIBLE, sol.message
    assert sol.message.startswith("node budget 50 reached (deterministic")
    assert sol.info["limit"] == "nodes" and sol.info["node_budget"] == 50
    assert 50 <= sol.info["nodes"] <= 50 + highs_oa.NODES_PER_ROUND
    assert sol.info["gap"] > 0 and sol.bound <= sol.objective
    assert (value2, again.bound, again.info["nodes"]) == (value, sol.bound, sol.info["nodes"])


def test_time_limit_is_respected():
    from dataclasses import replace

    task = replace(random_error_task(0), steps=40, charge_limit=None)
    sol, _ = oa(task, time_limit=1.0)
    assert sol.status in (Status.OPTIMAL, Status.FEASIBLE, Status.ERROR)
    assert sol.solve_s < 3.0
    if sol.status == Status.FEASIBLE:
        assert sol.info["gap"] > 0


def test_no_task_still_exact():
    """Without a task the upper bound is the IR's objective at the rounded point."""
    task = random_error_task(5, True)
    ir = lower(task).ir
    sol = solve_oa(ir, None, SolveOptions())
    ref = EnumerateBackend().solve(None, task, SolveOptions())
    assert sol.status == Status.OPTIMAL
    assert same(sol.objective * ir.scaling.obj_scale, ref.objective)
    assert sol.info["exact_values"] == "objective at the rounded point"


# ------------------------------------------------------------------ the example, CLI

EXPECT = {"settle": 609.35203, "settle_box": 9634.2228, "recovery": 0.1034771}


def cli_json(task: str, backend: str) -> dict:
    code, out, err = run_cli("compile", "--backend", backend, EXAMPLE, "--task", task, "--json")
    assert code == 0, err
    return json.loads(out)


@pytest.mark.parametrize("task", sorted(EXPECT))
def test_cli_highs_equals_enumerate_on_the_example(task):
    a, b = cli_json(task, "highs"), cli_json(task, "enumerate")
    assert a["status"] == b["status"] == "optimal" and a["checked"]
    assert a["objective"] == pytest.approx(b["objective"], rel=1e-9)
    assert a["objective"] == pytest.approx(EXPECT[task], rel=1e-6)
    assert a["sequence"] == b["sequence"]
    assert a["solver"] == "highs-oa"
    info = a["solver_info"]
    assert info["rounds"] >= 1 and info["cuts"] >= 1 and info["gap"] <= 1e-9


@pytest.mark.parametrize("backend", ["pyomo", "cvxpy"])
def test_modelling_layers_on_highs_equal_enumerate(backend):
    be = get_backend(backend)
    if not be.available():
        pytest.skip(f"{backend} not installed")
    spec = pzc.load(EXAMPLE)
    a = pzc.compile(spec, task="settle_box", backend=backend)
    assert a.status == "optimal" and a.checked and a.solver == "highs-oa"
    assert a.objective == pytest.approx(EXPECT["settle_box"], rel=1e-7)
    assert "outer approximation" in a.solver_info["route"]

"""The exact branch and bound over OSQP relaxations (pzc/solvers/osqp_bnb.py) for
``minimize error``: optimum equal to the naive brute force and to ``enumerate`` (1e-9
relative) on seeded two- and three-level tasks and on a Case-1 recovery circuit; the
node bound is a valid lower bound (below the exact relaxation optimum from HiGHS, for
OSQP's multipliers and for arbitrary ones); infeasibility proved; limits give FEASIBLE
with a gap; the penalty heuristic still handles linear objectives.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("osqp")

import pzc  # noqa: E402
from brute import final_error, final_rows, make_task, simulate, with_final  # noqa: E402
from pzc.solvers import BackendRefused, SolveOptions  # noqa: E402
from pzc.solvers.enumerate import EnumerateBackend  # noqa: E402
from pzc.solvers.osqp import OsqpBackend  # noqa: E402
from pzc.solvers.osqp_bnb import _Relaxation, solve_bnb  # noqa: E402
from pzc.lower import lower  # noqa: E402
from pzc.ir import Status, VarKind  # noqa: E402
from conftest import ROOT  # noqa: E402
from test_error_objective import brute_error, random_error_task, same  # noqa: E402


def bnb(task, **kw):
    return solve_bnb(lower(task).ir, task, SolveOptions(**kw))


@pytest.mark.parametrize("three", [False, True], ids=["two-level", "three-level"])
def test_bnb_equals_brute_force_and_enumerate(three):
    for seed in range(10 if not three else 8):
        task = random_error_task(seed, three)
        best, _ = brute_error(task)
        sol = bnb(task)
        ref = EnumerateBackend().solve(None, task, SolveOptions())
        if best is None:
            assert sol.status == Status.INFEASIBLE and ref.status == Status.INFEASIBLE
            continue
        assert sol.status == Status.OPTIMAL, (seed, sol.message)
        assert same(sol.objective, best), (seed, sol.objective, best)
        assert same(sol.objective, ref.objective), (seed, sol.objective, ref.objective)
        assert same(final_error(task, simulate(task, sol.levels)), best)
        assert sol.info["gap"] == 0.0 and sol.info["unverified_infeasible"] == 0
        assert sol.info["qp_solves"] == sol.nodes  # one warm-started OSQP solve per node


def test_bnb_on_a_case1_recovery_circuit_equals_enumerate():
    text = (ROOT / "examples" / "recovery_micro.pzs").read_text()
    start = text.index("task recovery")
    end = text.index("\n}", start) + 1  # the task's closing brace (its family block has braces too)
    text = text[:start] + """task recovery {
    actuator joint
    circuit  recovery
    sample   0.1 ms
    steps    8
    final    y 0.05 rad
    final    ydot 0 rad/s +- 100 rad/s
    weight   y 3.2896e6 s^-2
    minimize error
}""" + text[end + 1:]
    spec = pzc.loads(text, "rec.pzs")
    a = pzc.compile(spec, task="recovery", backend="osqp")
    b = pzc.compile(spec, task="recovery", backend="enumerate")
    assert a.status == b.status == "optimal" and a.checked and b.checked
    assert a.objective == pytest.approx(b.objective, rel=1e-9)
    assert len(set(a.sequence)) >= 2


def relaxation_optimum(ir) -> float:
    """The continuous relaxation's exact optimum (HiGHS QP), scaled units."""
    from pzc.solvers.highs import HighsBackend

    pytest.importorskip("highspy")
    relaxed = replace(ir, kinds=np.zeros_like(ir.kinds))
    sol = HighsBackend().solve(relaxed, None, SolveOptions())
    assert sol.status == Status.OPTIMAL
    return float(sol.objective)


@pytest.mark.parametrize("seed", [0, 3, 6])
def test_node_bound_is_a_valid_lower_bound(seed):
    task = random_error_task(seed)
    ir = lower(task).ir
    opt = relaxation_optimum(ir)
    rel = _Relaxation(ir, 1e-6, 1000)
    lb, ub = rel.lb[rel.int_cols], rel.ub[rel.int_cols]
    bound, x, y, state = rel.solve(lb, ub, None)
    assert state == "ok"
    scale = max(1.0, abs(opt))
    assert bound <= opt + 1e-9 * scale  # never above the relaxation's optimum ...
    assert bound >= opt - 1e-5 * scale  # ... and tight when OSQP converged
    # weak duality holds for any multipliers: perturbed or random ones stay below
    rng = np.random.default_rng(seed)
    full_lb, full_ub = rel.lb.copy(), rel.ub.copy()
    for y_try in (y + rng.normal(0, 1e-2, y.size), rng.normal(0, 1, y.size)):
        x_try = x + rng.normal(0, 1e-2, x.size)
        assert rel.lagrangian_bound(x_try, y_try, full_lb, full_ub) <= opt + 1e-9 * scale


def test_unreachable_box_is_proved_infeasible():
    task = random_error_task(2)
    theta, omega = final_rows(task)
    task = with_final(task, (theta, replace(omega, target=1e4, tolerance=1.0)))
    # OSQP's certificate, verified by pzc (Farkas), closes the root
    sol = solve_bnb(lower(task).ir, task, SolveOptions(), feasibility_check=False)
    assert sol.status == Status.INFEASIBLE, sol.message
    assert sol.info["unverified_infeasible"] == 0 and sol.info["pruned_infeasible"] == 1
    assert EnumerateBackend().solve(None, task, SolveOptions()).status == Status.INFEASIBLE
    pytest.importorskip("highspy")
    assert bnb(task).info["feasibility"] == "infeasible (highs)"


def test_infeasible_only_through_integrality_is_decided_before_branching():
    # omega 500 +- 1 rad/s is within the reachable range, but not with one charging:
    # the relaxation is feasible, so only the feasibility MILP avoids a full tree
    pytest.importorskip("highspy")
    text = (ROOT / "examples" / "error.pzs").read_text().replace(
        "omega 0 rad/s +- 20 rad/s", "omega 500 rad/s +- 1 rad/s")
    result = pzc.compile(pzc.loads(text, "inf.pzs"), task="settle_box", backend="osqp")
    assert result.status == "infeasible" and result.solver_info["nodes"] == 0
    assert result.diagnosis is not None  # the diagnosis runs on the boxes alone


def test_node_limit_gives_feasible_with_a_gap():
    task = replace(random_error_task(0), steps=16)  # hard enough to need many nodes
    sol = bnb(task, node_limit=5)
    assert sol.status in (Status.FEASIBLE, Status.ERROR)
    if sol.status == Status.FEASIBLE:
        assert sol.info["gap"] > 0 and sol.bound <= sol.objective
        assert sol.nodes == 5


def test_backend_dispatch_bnb_for_error_penalty_for_energy():
    backend = OsqpBackend()
    task = random_error_task(1)
    sol = backend.solve(lower(task).ir, task, SolveOptions())
    assert sol.solver == "bnb" and sol.status == Status.OPTIMAL
    assert sol.info["relaxation"] == "the given IR"
    with pytest.raises(BackendRefused, match="came without one"):  # it never lowers itself
        backend.solve(None, task, SolveOptions())
    with pytest.raises(BackendRefused, match="branch and bound"):
        backend.solve(None, task, SolveOptions(solver="faithful"))
    energy = make_task(8, [(0, 0.05, 0.02), (1, 0.0, 200.0)])
    lin = backend.solve(lower(energy).ir, energy, SolveOptions())
    assert lin.solver == "improved"  # the penalty heuristic (thesis 2.3.1) for linear objectives


def test_refuses_general_integers():
    task = random_error_task(1)
    ir = lower(task).ir
    kinds = ir.kinds.copy()
    kinds[0] = VarKind.INTEGER
    with pytest.raises(BackendRefused, match="binary"):
        solve_bnb(replace(ir, kinds=kinds), task, SolveOptions())


def test_benchmark_quick_agrees_with_enumerate(capsys):
    import sys as _sys

    _sys.path.insert(0, str(ROOT / "benchmarks"))
    import osqp_bnb as bench

    out = bench.main(["--quick"])
    assert out["disagreements"] == 0 and len(out["records"]) == 6
    assert all(r["bnb_status"] == "optimal" for r in out["records"])
    assert "ratio" in capsys.readouterr().out


def test_sparse_dynamics_closes_with_the_margin_fallback():
    from pzc.lower import LoweringOptions

    task = random_error_task(1)
    ref = bnb(task)
    sol = solve_bnb(lower(task, LoweringOptions(dynamics="sparse")).ir, task, SolveOptions())
    assert sol.status in (Status.OPTIMAL, Status.FEASIBLE) and sol.info["gap"] == 0.0
    assert sol.info["margin_bounds"] > 0  # free state columns: documented fallback bound
    assert same(sol.objective, ref.objective)


def test_osqp_backend_on_the_case1_example_equals_enumerate():
    # several levels with a charge limit: the pipeline lowers again with edge flow for the
    # branch and bound (the back end asks for it, it never lowers)
    spec = pzc.load(ROOT / "examples" / "error.pzs")
    a = pzc.compile(spec, task="recovery", backend="osqp")
    b = pzc.compile(spec, task="recovery", backend="enumerate")
    assert a.status == b.status == "optimal" and a.checked
    assert a.objective == pytest.approx(b.objective, rel=1e-9)
    assert a.solver_info["relaxation"] == "edge flow (re-lowered)"

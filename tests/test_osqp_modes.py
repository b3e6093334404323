"""The osqp penalty method on mode circuits (thesis Case 2, pzc/solvers/osqp_modes.py).

Random small mode tasks (tests/mode_tasks.py, N = 4, energy drawn) are checked against
brute force: every answer is a legal sequence, FEASIBLE answers re-simulate inside the
final boxes and are never better than the optimum, and the counts of optima reached by
each method are pinned (measured, so a regression fails). The example
recovery_dynamic least_energy runs through the CLI with its numbers pinned.
"""
import json
from dataclasses import replace
from functools import lru_cache

import pytest

pytest.importorskip("osqp")

from conftest import EXAMPLES, run_cli  # noqa: E402
from mode_tasks import brute_force, random_mode_task  # noqa: E402

from pzc.solvers import BackendRefused, SolveOptions, get_backend  # noqa: E402
from pzc.lower import lower  # noqa: E402
from pzc.ir import Status  # noqa: E402

SEEDS = range(10)
STEPS = 4
#: measured on SEEDS (both methods, default weights): optima reached / FEASIBLE answers
IMPROVED_OPTIMA, IMPROVED_FEASIBLE = 10, 10
FAITHFUL_OPTIMA, FAITHFUL_FEASIBLE = 9, 9


def _task(seed: int):
    """random_mode_task with eq 3.12 replaced by the drawn energy (the only energy the
    MILP, hence the relaxation, expresses)."""
    task = random_mode_task(seed, STEPS)
    return replace(task, energy_convention="drawn") if task.objective == "energy" else task


@lru_cache(maxsize=None)
def _outcomes():
    """seed -> (task, brute-force optimum, {method: Solution})."""
    be = get_backend("osqp")
    be.reference = False  # the gap is checked separately; brute force is the reference here
    out = {}
    for seed in SEEDS:
        task = _task(seed)
        ir = lower(task).ir
        best, _ = brute_force(task)
        out[seed] = (task, best, {m: be.solve(ir, task, SolveOptions(solver=m))
                                  for m in ("faithful", "improved")})
    be.reference = True
    return out


def _final_signals(task, seq):
    c = task.run(seq)
    return [(row, (fr + phi @ c[:, load.node])[row.signal])
            for load, phi, fr in zip(task.loads, task.input_maps(), task.free_responses())
            for row in load.final]


def _is_optimal(task, value, best) -> bool:
    return abs(value - best) <= 1e-7 * max(abs(best), 1e-12) + 1e-12


def test_answers_are_legal_inside_and_never_beat_brute_force():
    for seed, (task, best, sols) in _outcomes().items():
        assert best is not None, seed  # random_mode_task is feasible by construction
        for method, sol in sols.items():
            assert sol.status in (Status.FEASIBLE, Status.ERROR), (seed, method, sol.status)
            assert sol.solver == method
            if sol.status != Status.FEASIBLE:
                continue
            seq = [int(m) for m in sol.levels]
            assert len(seq) == task.steps and task.legal(seq)
            for row, s in _final_signals(task, seq):
                assert row.lo - 1e-9 * max(abs(row.lo), abs(row.hi)) <= s
                assert s <= row.hi + 1e-9 * max(abs(row.lo), abs(row.hi))
            cost = task.sequence_cost(seq)
            if task.charge_limit is not None:
                assert cost["charges"] <= task.charge_limit
            if task.objective == "energy":
                assert sol.objective == pytest.approx(cost["energy_J"], rel=1e-12)
                assert sol.objective >= best * (1 - 1e-9)
            else:  # maximize final us
                assert sol.objective == pytest.approx(task.run(seq)[-1, task.objective_node])
                assert sol.objective <= best + 1e-9 * max(1.0, abs(best))


def test_measured_optima_counts():
    counts = {m: [0, 0] for m in ("faithful", "improved")}
    for task, best, sols in _outcomes().values():
        for method, sol in sols.items():
            if sol.status == Status.FEASIBLE:
                counts[method][1] += 1
                counts[method][0] += _is_optimal(task, sol.objective, best)
    assert counts["improved"] == [IMPROVED_OPTIMA, IMPROVED_FEASIBLE]
    assert counts["faithful"] == [FAITHFUL_OPTIMA, FAITHFUL_FEASIBLE]
    assert {t.objective for t, _, _ in _outcomes().values()} == {"energy", "final"}


def test_minimize_switches_reaches_brute_force():
    # the objective of the IR's switches pass, recounted as mode changes
    for seed in (3, 5):
        task = replace(random_mode_task(seed, STEPS), objective="switches", sense="minimize",
                       objective_node=None, energy_convention="drawn")
        best, _ = brute_force(task)
        sol = get_backend("osqp").solve(lower(task).ir, task, SolveOptions())
        assert sol.status == Status.FEASIBLE and sol.objective == best == 2.0
        assert sol.info["gap"] == 0.0


def test_info_carries_method_weights_iterations_and_gap():
    task = _task(3)
    ir = lower(task).ir
    sol = get_backend("osqp").solve(ir, task, SolveOptions())
    assert sol.status == Status.FEASIBLE and sol.solver == "improved"
    info = sol.info
    assert info["method"] == "improved" and info["weights"]["w1"] == [0.1, 1.0, 10.0]
    assert all(it["qp_solves"] >= 1 for it in info["iterations"].values())
    assert info["reference"] == "enumerate (exact DP)"
    ref = info["reference_objective"]
    sign = -1.0 if task.sense == "maximize" else 1.0
    assert info["gap"] == pytest.approx(sign * (sol.objective - ref) / abs(ref), abs=1e-12)
    assert info["gap"] >= -1e-9
    faithful = get_backend("osqp").solve(ir, task, SolveOptions(solver="faithful"))
    assert faithful.info["method"] == "faithful" and faithful.info["weights"]["w1"] == 1.0
    assert "rounded_violation" in faithful.info and faithful.status != Status.OPTIMAL


def test_eq_3_12_on_a_dynamic_circuit_is_refused_naming_enumerate():
    import pzc

    text = (EXAMPLES / "recovery_dynamic.pzs").read_text()
    head, tail = text.split("task least_energy", 1)
    tail = tail.replace("energy   drawn", "energy   quadratic", 1)
    spec = pzc.loads(head + "task least_energy" + tail)
    with pytest.raises(BackendRefused, match="--backend enumerate"):
        pzc.compile(spec, "least_energy", backend="osqp")


def test_cli_recovery_dynamic_least_energy_json():
    code, stdout, stderr = run_cli("compile", "--backend", "osqp", "examples/recovery_dynamic.pzs",
                                   "--task", "least_energy", "--json")
    assert code == 0, stderr
    out = json.loads(stdout)
    assert out["status"] == "feasible" and out["checked"] is True
    assert out["solver"] == "improved"  # osqp's own answer, not the DP's
    assert out["certificate"]["proved_by"] is None
    assert all(out["final_inside"].values())
    info = out["solver_info"]
    assert info["method"] == "improved" and info["reference"] == "enumerate (exact DP)"
    # measured: 800 nJ (two chargings' worth) against the DP's 400 nJ optimum
    assert out["energy_J"] == pytest.approx(8e-7, rel=1e-9)
    assert info["reference_objective"] == pytest.approx(4e-7, rel=1e-9)
    assert info["gap"] == pytest.approx(1.0, rel=1e-9)
    # the answer closes the supply three times; the solve with at most two closings (with
    # the sweep's best w1) finds no sequence inside the box, so the tightening stops there
    assert out["charges"] == 3
    assert info["tightening"] == [{"charge_limit": 2, "w1": 0.1, "found": False}]


#: measured on seeds 100..111 (N = 6, 7, 8) against the exact mode DP: optima / feasible
LONG_IMPROVED = (12, 12)
LONG_FAITHFUL = (3, 3)


@pytest.mark.slow
def test_longer_random_tasks_against_the_exact_dp():
    from pzc.solvers.enumerate_modes import solve_modes

    be = get_backend("osqp")
    counts = {"faithful": [0, 0], "improved": [0, 0]}
    for seed in range(100, 112):
        task = random_mode_task(seed, 6 + seed % 3)
        if task.objective == "energy":
            task = replace(task, energy_convention="drawn")
        ref = solve_modes(task)
        assert ref.status == Status.OPTIMAL
        ir = lower(task).ir
        for method in counts:
            sol = be.solve(ir, task, SolveOptions(solver=method))
            assert sol.status in (Status.FEASIBLE, Status.ERROR)
            if sol.status == Status.FEASIBLE:
                assert task.legal(sol.levels)
                assert sol.info["gap"] >= -1e-9
                counts[method][1] += 1
                counts[method][0] += _is_optimal(task, sol.objective, ref.objective)
    assert tuple(counts["improved"]) == LONG_IMPROVED
    assert tuple(counts["faithful"]) == LONG_FAITHFUL

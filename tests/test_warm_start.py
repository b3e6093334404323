"""Warm starts (pzc/solvers/start.py, pzc/lower/encode.py, pzc.pipeline.with_start): the
start is a point of the IR (every row holds), it never changes an optimum (with and
without it the MILP proves the brute-force optimum), and solver_info reports it."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import run_cli
from brute import brute_force, onoff_graph, random_box_task, three_level_graph
from hypothesis import given, settings
from hypothesis import strategies as st
from mode_tasks import brute_force as mode_brute_force
from mode_tasks import random_mode_task

from pzc.ir import Status
from pzc.lower import LoweringOptions, lower
from pzc.lower.encode import START_TOLERANCE, encode, encode_start
from pzc.pipeline import report_start, with_start
from pzc.solvers import SolveOptions, get_backend
from pzc.solvers.start import MAX_PULSES, PULSE_SEARCH, pulse_search

LEVEL_FORMULATIONS = [LoweringOptions(t, d) for t in ("pairwise", "edgeflow")
                      for d in ("condensed", "sparse")]
CIRCUIT_FORMULATIONS = [LoweringOptions(transitions=t, products=p) for t in ("pairwise", "edgeflow")
                        for p in ("hull", "bigm", "naive")]


def solve(task, lowered, backend: str, warm: bool):
    """(task-level Solution, the start's report) of one back end, with or without a start."""
    be = get_backend(backend)
    options, report = with_start(task, lowered, be, SolveOptions(warm_start=warm))
    return report_start(lowered.invert(be.solve(lowered.ir, task, options)), report), report


def physical(lowered, start) -> float:
    """A start's IR objective in the task's units."""
    scaling = lowered.ir.scaling
    return start.objective * (scaling.obj_scale if scaling is not None else 1.0)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), three=st.booleans(),
       objective=st.sampled_from(["energy", "switches"]), limit=st.sampled_from([None, 1, 2]),
       formulation=st.sampled_from(LEVEL_FORMULATIONS))
def test_a_start_never_changes_the_optimum_of_a_level_task(seed, three, objective, limit, formulation):
    rng = np.random.default_rng(seed)
    steps = int(rng.integers(4, 8 if three else 11))
    task = random_box_task(rng, three_level_graph() if three else onoff_graph(), steps, objective, limit)
    best, _ = brute_force(task)
    lowered = lower(task, formulation)
    cold, no_report = solve(task, lowered, "highs", warm=False)
    warm, report = solve(task, lowered, "highs", warm=True)
    assert no_report is None and "warm_start" not in cold.info
    assert warm.info["warm_start"] is report
    if best is None:
        assert cold.status == warm.status == Status.INFEASIBLE
        assert report["accepted"] is False  # nothing feasible to start from
        return
    assert cold.status == warm.status == Status.OPTIMAL
    assert warm.objective == pytest.approx(cold.objective, rel=1e-7, abs=1e-15)
    assert warm.objective == pytest.approx(best, rel=1e-7, abs=1e-15)
    if report["accepted"]:  # a start is a legal, feasible sequence: never below the optimum
        assert report["objective"] >= best * (1 - 1e-9) - 1e-15


@pytest.mark.parametrize("formulation", LEVEL_FORMULATIONS, ids=lambda o: f"{o.transitions}-{o.dynamics}")
def test_the_encoded_pulse_train_is_a_point_of_the_ir_with_its_own_cost(formulation):
    task = random_box_task(np.random.default_rng(7), three_level_graph(), 8, "energy", 2)
    found = pulse_search(task, MAX_PULSES)
    assert found.source == PULSE_SEARCH and found.modes is not None
    lowered = lower(task, formulation)
    start, why = encode_start(lowered, found.modes, found.source, found.objective)
    assert why == "" and lowered.ir.max_violation(start.x) <= START_TOLERANCE
    assert physical(lowered, start) == pytest.approx(task.objective_value(found.modes), rel=1e-9)
    # the inverse of the encoding is the sequence
    sol = lowered.invert(replace(get_backend("highs").solve(lowered.ir, task, SolveOptions()),
                                 x=start.x, levels=None, status=Status.FEASIBLE))
    assert list(sol.levels) == list(found.modes)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), three=st.booleans(), limit=st.sampled_from([None, 1, 2]))
def test_a_few_pulse_train_is_legal_feasible_and_never_below_the_optimum(seed, three, limit):
    rng = np.random.default_rng(seed)
    task = random_box_task(rng, three_level_graph() if three else onoff_graph(),
                           int(rng.integers(4, 8 if three else 11)), "energy", limit)
    best, _ = brute_force(task)
    found = pulse_search(task, MAX_PULSES)
    if best is None:
        assert found.modes is None
        return
    if found.modes is None:
        return  # the optimum needs more than MAX_PULSES pulses
    pulses = int(np.sum(np.diff(np.concatenate([[0], found.modes != 0]).astype(int)) == 1))
    assert pulses <= MAX_PULSES and task.legal(found.modes)
    assert found.objective == pytest.approx(task.objective_value(found.modes))
    assert found.objective >= best * (1 - 1e-9)
    start, why = encode_start(lower(task), found.modes, found.source)
    assert why == ""


@pytest.mark.parametrize("formulation", CIRCUIT_FORMULATIONS, ids=lambda o: f"{o.transitions}-{o.products}")
@pytest.mark.parametrize("seed", [3, 11, 12])
def test_a_circuit_sequence_encodes_to_a_point_of_the_ir_with_its_own_cost(seed, formulation):
    task = random_mode_task(seed, steps=4)
    if task.objective == "energy" and task.energy_convention == "quadratic":
        task = replace(task, energy_convention="drawn")  # eq 3.12 has no MILP on a circuit
    best, seq = mode_brute_force(task)
    assert seq is not None
    lowered = lower(task, formulation)
    start, why = encode_start(lowered, seq, "brute force")
    assert why == "", why
    assert physical(lowered, start) == pytest.approx(task.objective_value(seq), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("seed", [3, 12])
def test_the_dp_incumbent_starts_the_circuit_milp_without_changing_its_optimum(seed):
    task = random_mode_task(seed, steps=4)
    if task.objective == "energy" and task.energy_convention == "quadratic":
        task = replace(task, energy_convention="drawn")
    best, _ = mode_brute_force(task)
    lowered = lower(task)
    cold, _ = solve(task, lowered, "highs", warm=False)
    warm, report = solve(task, lowered, "highs", warm=True)
    assert report["source"] == "dp-incumbent" and report["accepted"] is True
    assert warm.status == cold.status == Status.OPTIMAL
    assert warm.objective == pytest.approx(best, rel=1e-7, abs=1e-9)
    assert cold.objective == pytest.approx(best, rel=1e-7, abs=1e-9)


def test_a_start_that_breaks_a_row_is_dropped_and_says_why():
    task = random_box_task(np.random.default_rng(3), onoff_graph(), 8, "energy")
    lowered = lower(task)
    rest = np.zeros(task.steps, dtype=int)  # never leaves off: misses the final box
    start, why = encode_start(lowered, rest, "test")
    assert start is None and "violates a row or bound of the IR" in why
    x = encode(lowered, rest)
    assert lowered.ir.max_violation(x) > START_TOLERANCE


@pytest.mark.parametrize("backend", ["highs", "pyomo"])
def test_solver_info_reports_the_start(backend):
    code, out, _ = run_cli("compile", "examples/brief.pzs", "--json", "--backend", backend)
    assert code == 0
    result = json.loads(out)
    start = result["solver_info"]["warm_start"]
    assert start["source"] == PULSE_SEARCH and start["accepted"] is True
    assert start["objective"] == pytest.approx(result["energy_J"], rel=1e-9)  # one pulse is optimal
    assert "start_s" in result["timings"]


def test_no_start_is_looked_for_when_the_solver_takes_none():
    """cvxpy's HIGHS interface starts only from its own previous solve."""
    task = random_box_task(np.random.default_rng(5), onoff_graph(), 8, "energy")
    options, report = with_start(task, lower(task), get_backend("cvxpy"), SolveOptions())
    assert report is None and options.start is None


def test_no_warm_start_switches_the_search_off():
    code, out, _ = run_cli("compile", "examples/brief.pzs", "--json", "--no-warm-start")
    assert code == 0
    result = json.loads(out)
    assert "warm_start" not in result["solver_info"] and "start_s" not in result["timings"]

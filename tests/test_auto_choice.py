"""``--backend auto`` (pzc.solvers.choose, pzc.pipeline): the back end it picks returns
the same optimum as every other exact back end, the choice is a function of the task
alone (no clock), and the report says what ran and why."""
from __future__ import annotations

import json
import time
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import brute
import mode_tasks
from conftest import run_cli
from pzc import certify
from pzc.ir import Status
from pzc.lower import LoweringOptions
from pzc.pipeline import Compiled, build, load, lower_task, solve
from pzc.solvers import BackendRefused, SolveOptions, choose, dp_finite, get_backend, names_with
from pzc.solvers.exact import objective_scale

EXACT = [n for n in names_with("exact") if get_backend(n).available()]
BUDGET = certify.CERTIFICATE_MAX_EXPANDED


def compiled_of(task) -> Compiled:
    """A SwitchedTask built without a spec, lowered as pzc.pipeline.build lowers."""
    options = LoweringOptions().resolved()
    lowered, note = lower_task(task, options)
    return Compiled(None, None, task, lowered, options, 0.0, note)


def same(a, b, task) -> bool:
    return certify.agrees(a, b, objective_scale(task))


def assert_auto_agrees(compiled, backends=EXACT):
    sol, _ = solve(compiled, "auto", SolveOptions())
    assert sol.info["backend"] in EXACT and sol.info["chosen_by"].startswith("auto: ")
    for name in backends:
        other, _ = solve(compiled, name, SolveOptions())
        unproved = sol.status == Status.OPTIMAL and other.status == Status.FEASIBLE  # e.g. the OA
        # stopping at a relative gap of 1e-8 ("no new cut point"): honest, and the same optimum
        assert other.status == sol.status or unproved, (name, other.status, sol.status, other.message)
        if sol.status == Status.OPTIMAL:
            assert same(sol.objective, other.objective, compiled.switched), (name, sol.objective,
                                                                             other.objective)
    return sol


# ---------------------------------------------------------------- the same optimum
@pytest.mark.parametrize("path,task", [("brief.pzs", "step"), ("table21.pzs", "strict"),
                                       ("table21.pzs", "too_short"), ("error.pzs", "settle"),
                                       ("recovery_micro.pzs", "onoff"),
                                       ("two_actuators.pzs", "too_short")])
def test_auto_matches_every_exact_back_end_on_examples(examples, path, task):
    compiled = build(load(examples / path), task)
    assert_auto_agrees(compiled)


@pytest.mark.slow
@pytest.mark.parametrize("path,task", [("table33.pzs", "recovery"), ("recovery_macro.pzs", "measured"),
                                       ("mems_joint.pzs", "reach"), ("error.pzs", "recovery"),
                                       ("gait_study.pzs", "one_switching")])
def test_auto_matches_every_exact_back_end_on_larger_examples(examples, path, task):
    assert_auto_agrees(build(load(examples / path), task))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), steps=st.integers(3, 9), three=st.booleans(),
       objective=st.sampled_from(["energy", "switches", "error"]), limit=st.sampled_from([None, 1, 2]))
def test_auto_matches_brute_force_and_highs_on_random_level_tasks(seed, steps, three, objective, limit):
    rng = np.random.default_rng(seed)
    if objective == "error":
        task = brute.error_task(rng, steps, three)
    else:
        graph = brute.three_level_graph() if three else brute.onoff_graph()
        task = brute.random_box_task(rng, graph, steps, objective, limit)
    sol = assert_auto_agrees(compiled_of(task), ["highs"])
    best, _ = brute.brute_force(task)
    if best is None:
        assert sol.status == Status.INFEASIBLE
    else:
        assert sol.status == Status.OPTIMAL and same(sol.objective, best, task)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000))
@example(seed=5402)  # infeasible: its charge limit rules out the centred sequence
def test_auto_matches_brute_force_and_highs_on_random_mode_tasks(seed):
    task = mode_tasks.random_mode_task(seed, steps=4)
    sol = assert_auto_agrees(compiled_of(task), ["highs"])
    value, _ = mode_tasks.brute_force(task)
    if value is None:  # a charge limit can rule out the sequence the final box was centred on
        assert sol.status == Status.INFEASIBLE
    else:
        assert sol.status == Status.OPTIMAL and certify.agrees(sol.objective, value, objective_scale(task))
    assert sol.info["backend"] == "enumerate"  # the circuit DP decided it within its budget


# ---------------------------------------------------------------- the choice
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(1, 14), three=st.booleans())
def test_predicted_half_paths_are_the_searchs_counts(seed, steps, three):
    graph = brute.three_level_graph() if three else brute.onoff_graph()
    task = brute.random_box_task(np.random.default_rng(seed), graph, steps)
    sol = dp_finite.MeetInTheMiddle().solve(task, SolveOptions())
    if "paths" in sol.info:  # not decided before the split (an unreachable box)
        assert choose.half_paths(task) == tuple(sol.info["paths"])


def test_a_charge_limit_counts_only_the_paths_within_it():
    task = brute.make_task(20, [(0, 0.1, 0.05)], charge_limit=1)
    free = brute.make_task(20, [(0, 0.1, 0.05)])
    sol = dp_finite.MeetInTheMiddle().solve(task, SolveOptions())
    heads, tails = choose.half_paths(task)
    assert (heads, tails) < choose.half_paths(free) == (1024, 1024)
    # at most one charging: never fewer than the distinct points the search keeps
    assert heads >= sol.info["unique"][0] and tails >= sol.info["unique"][1]


def test_the_choice_reads_no_clock(examples, monkeypatch):
    tasks = [build(load(examples / p), t).switched for p, t in
             [("brief.pzs", "step"), ("gait_study.pzs", "loose"), ("table33.pzs", "recovery"),
              ("error.pzs", "recovery")]]
    first = [choose.choose(t, True, BUDGET) for t in tasks]

    def no_clock(*_):
        raise AssertionError("the choice read a clock")

    for name in ("time", "perf_counter", "monotonic", "process_time"):
        monkeypatch.setattr(time, name, no_clock)
    assert [choose.choose(t, True, BUDGET) for t in tasks] == first
    assert [c.backend for c in first] == ["enumerate", "highs", "enumerate", "enumerate"]


def test_a_named_solver_or_no_certificate_goes_to_the_milp(examples):
    brief = build(load(examples / "brief.pzs")).switched
    circuit = build(load(examples / "table33.pzs"), "recovery").switched
    assert choose.choose(brief, True, BUDGET, solver="highs").backend == "highs"
    assert choose.choose(circuit, True, BUDGET, certify=False).backend == "highs"
    assert choose.choose(circuit, False, BUDGET).backend == "enumerate"


# ---------------------------------------------------------------- fallback and report
def test_when_the_exact_search_refuses_the_milp_answers_and_says_so(monkeypatch):
    def refuse(self, task, options):
        raise BackendRefused("enumeration too large (test)")

    monkeypatch.setattr(dp_finite.MeetInTheMiddle, "solve", refuse)
    task = brute.make_task(12, [(0, 0.1, 0.05), (1, 0.0, 50.0)])
    sol, _ = solve(compiled_of(task), "auto", SolveOptions())
    assert sol.status == Status.OPTIMAL and sol.info["backend"] == "highs"
    assert sol.info["chosen_by"].endswith("enumerate refused (enumeration too large (test)), "
                                          "so highs answered")


def test_when_the_circuit_dp_stops_the_milp_answers_with_the_stop_as_its_certificate(monkeypatch):
    monkeypatch.setattr(certify, "CERTIFICATE_MAX_EXPANDED", 5)
    task = replace(mode_tasks.random_mode_task(3, steps=4), energy_convention="drawn")
    sol, _ = solve(compiled_of(task), "auto", SolveOptions())
    assert sol.info["backend"] == "highs" and "so highs answered" in sol.info["chosen_by"]
    assert "stopped" in sol.info["chosen_by"]
    cert = sol.info["certificate"]
    assert cert["proved_by"] == "highs" and cert["exact"]["status"] == "not used"
    value, _ = mode_tasks.brute_force(task)
    assert certify.agrees(sol.objective, value, objective_scale(task))


def test_the_report_says_what_ran_and_why():
    status, out, _ = run_cli("compile", "examples/brief.pzs", "--json")
    res = json.loads(out)
    assert status == 0 and res["backend"] == "enumerate" and res["solver"] == "meet-in-the-middle"
    assert res["solver_info"]["chosen_by"] == "auto: predicted 1,024 paths in the larger half <= 65,536"
    status, out, _ = run_cli("compile", "examples/brief.pzs")
    assert out.splitlines()[:2] == [
        "task step: optimal  (backend enumerate, solver meet-in-the-middle)",
        "  back end chosen by auto: predicted 1,024 paths in the larger half <= 65,536"]
    status, out, _ = run_cli("compile", "examples/brief.pzs", "--backend", "highs")
    assert "chosen by" not in out and "(backend highs, solver highs)" in out


def test_minimize_error_goes_to_the_exact_search_up_to_its_own_budget():
    """No crossover on the calibration grid (benchmarks/auto_choice.py): the pairs limit
    of the choice is the search's refusal limit."""
    assert choose.MAX_PAIRS == dp_finite.DEFAULT_MAX_PAIRS

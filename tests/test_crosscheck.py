"""Random small tasks: every lowering formulation against naive brute force, and scaling.
(Every back end against brute force is tests/conformance; the exact signal range is
tests/test_diagnose.py.)

The brute force (tests/brute.py) shares no code with the compiler: it walks every
level sequence, simulates x <- A x + B u and prices steps from the graph itself.
"""
from __future__ import annotations

import numpy as np
import pytest
from brute import brute_force, make_task, onoff_graph, random_box_task, simulate, three_level_graph
from pzc.check import check, sequence_cost
from pzc.solvers import SolveOptions, get_backend
from pzc.lower import LoweringOptions, lower
from pzc.ir import Status

FORMULATIONS = [LoweringOptions(t, d) for t in ("edgeflow", "pairwise") for d in ("condensed", "sparse")]


def random_task(rng: np.random.Generator, three_levels: bool, objective: str, limit):
    graph = three_level_graph() if three_levels else onoff_graph()
    steps = int(rng.integers(5, 9 if three_levels else 11))
    return random_box_task(rng, graph, steps, objective, limit)


def solve_with(task, backend: str, options: LoweringOptions = LoweringOptions(),
               check_objective: bool = True):
    lowered = lower(task, options)
    raw = get_backend(backend).solve(lowered.ir, task, SolveOptions())
    if not raw.status.has_solution:
        return raw.status, None
    sol = lowered.invert(raw)
    levels = sol.levels
    if raw.levels is None and check_objective:
        assert sol.objective == pytest.approx(
            sequence_cost(task, levels).energy_J if task.objective == "energy"
            else sequence_cost(task, levels).switches, rel=1e-6, abs=1e-12)
    return sol.status, levels


def recount(task, levels) -> float:
    cost = sequence_cost(task, levels)
    assert cost.legal
    if task.charge_limit is not None:
        assert cost.charges <= task.charge_limit
    return cost.energy_J if task.objective == "energy" else float(cost.switches)


def assert_matches_brute(task, status, levels, best):
    if best is None:
        assert status == Status.INFEASIBLE
        return
    assert status == Status.OPTIMAL
    assert recount(task, levels) == pytest.approx(best, rel=1e-7, abs=1e-15)
    assert check(task, levels).ok


CASES = [(seed, three, obj, limit)
         for seed, (three, obj, limit) in enumerate([
             (False, "energy", None), (False, "switches", None), (False, "energy", 1),
             (True, "energy", None), (True, "switches", None), (True, "energy", 1),
             (False, "energy", 2), (True, "switches", 2)])]


@pytest.mark.parametrize("options", FORMULATIONS, ids=lambda o: f"{o.transitions}-{o.dynamics}")
@pytest.mark.parametrize("seed,three,objective,limit", CASES[:6])
def test_every_formulation_matches_brute_force(options, seed, three, objective, limit):
    task = random_task(np.random.default_rng(100 + seed), three, objective, limit)
    best, _ = brute_force(task)
    status, levels = solve_with(task, "highs", options)
    assert_matches_brute(task, status, levels, best)


def test_scaled_model_is_exact_and_the_unscaled_one_never_better():
    """Raw SI costs (4e-7 J) sit inside HiGHS's tolerances: without scaling HiGHS may stop
    at a worse sequence (docs/performance.md), never a better one."""
    task = make_task(20, [(0, 0.3, 0.01), (1, 0.0, 20.0)])
    _, scaled = solve_with(task, "highs")
    _, exact = solve_with(task, "enumerate")
    assert recount(task, scaled) == pytest.approx(recount(task, exact), rel=1e-9)
    # unscaled, the solver's own objective need not even match its sequence: 4e-7 J
    # indicator costs sit below its tolerances, so only the recount is compared
    status, raw = solve_with(task, "highs", LoweringOptions(scale=False), check_objective=False)
    if raw is not None:
        assert recount(task, raw) >= recount(task, scaled) * (1 - 1e-12)

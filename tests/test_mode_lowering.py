"""Case-2 lowering (mode automata with a continuous circuit state) against brute force.

What is proved here:
  * every formulation (pairwise / edge flow × hull / big-M from derived bounds / naive
    Vmin-Vmax big-M) reaches brute force's optimum on small random instances, and the
    decoded mode sequence is legal, within the charge limit and the final box, and its
    independent recount (ModeTask.run / sequence_cost) has that optimum;
  * the quadratic supply energy of eq 3.12 is refused with NotLinearisable;
  * the derived interval bounds contain every reachable circuit state (hypothesis);
  * a too small M (task.node_bounds) cuts the optimum off, the derived bounds never do;
  * the derived bounds are strictly tighter than [0, Vs] where the graph allows.
"""
from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mode_tasks import brute_force, random_mode_task, seven_mode_task
from pzc.solvers import SolveOptions, get_backend
from pzc.task.bounds import mode_bounds
from pzc.lower.modes import (MODE_PRODUCTS, MODE_TRANSITIONS, ModeLoweringOptions,
                                     NotLinearisable, lower_modes, product_residual)
from pzc.task.switched import Mode
from pzc.task.plant import FinalRow

COMBOS = [(t, p) for t in MODE_TRANSITIONS for p in MODE_PRODUCTS]
HIGHS = get_backend("highs")


def with_diode_guard(task):
    """w3 only conducts from the actuator to the storage: guard us - u <= 0."""
    i = task.mode_index("w3")
    w3 = task.modes[i]
    guarded = Mode(w3.name, w3.kind, w3.A, w3.b, np.array([[-1.0, 1.0]]), np.zeros(1),
                   w3.supplied)
    return replace(task, modes=task.modes[:i] + (guarded,) + task.modes[i + 1:],
                   name=task.name + "_guarded")


def instance(key: str):
    """Named test instances: random_mode_task(seed, steps) plus variants (energy always
    in the linear 'drawn' convention, a switches objective, a diode guard on w3)."""
    kind, seed, steps = key.split("-")
    task = random_mode_task(int(seed), int(steps))
    if task.objective == "energy":
        task = replace(task, energy_convention="drawn")
    if kind == "switches":
        task = replace(task, objective="switches", sense="minimize", objective_node=None)
    elif kind == "guard":
        task = with_diode_guard(task)
    return task


INSTANCES = ["plain-12-5", "plain-14-5", "plain-15-5", "plain-16-5", "plain-17-4",
             "plain-18-5", "plain-20-4", "plain-4-4", "switches-13-4", "guard-12-5",
             "guard-18-4"]


@lru_cache(maxsize=None)
def reference(key: str):
    return brute_force(instance(key))


def objective_tolerance(task) -> float:
    """HiGHS accepts rows violated by up to mip_feasibility_tolerance (1e-6, scaled
    units, i.e. about 1e-6 V on a voltage row); an objective 'final' maximises that."""
    if task.objective == "final":
        return 1e-6 * task.supply
    if task.objective == "energy":
        return 1e-6 * float(task.capacitances.max()) * task.supply ** 2
    return 1e-6


def solve(task, options):
    lowered = lower_modes(task, options)
    sol = lowered.invert(HIGHS.solve(lowered.ir, task, SolveOptions()))
    return lowered, sol, sol.x, sol.objective


def recount(task, seq) -> float:
    if task.objective == "final":
        return float(task.run(seq)[-1, task.objective_node])
    cost = task.sequence_cost(seq)
    return float(cost["switches"] if task.objective == "switches" else cost["energy_J"])


def final_ok(task, seq, rel=1e-6) -> bool:
    c = task.run(seq)
    for load, phi, free in zip(task.loads, task.input_maps(), task.free_responses()):
        s = free + phi @ c[:, load.node]
        for row in load.final:
            slack = rel * max(abs(row.lo), abs(row.hi), 1e-9)
            if not row.lo - slack <= s[row.signal] <= row.hi + slack:
                return False
    return True


@pytest.mark.parametrize("key", INSTANCES)
def test_every_formulation_matches_brute_force(key):
    task = instance(key)
    best, best_seq = reference(key)
    assert best is not None, "random instances are feasible by construction"
    tol = objective_tolerance(task)
    for transitions, products in COMBOS:
        lowered, sol, x, value = solve(task, ModeLoweringOptions(transitions, products))
        label = f"{key} {transitions}/{products}"
        assert sol.status.name == "OPTIMAL", label
        assert lowered.layout.formulation == products, label
        assert lowered.layout.transitions == transitions, label
        assert value == pytest.approx(best, rel=1e-7, abs=tol), label
        seq = sol.levels
        assert task.legal(seq), label
        counted = task.sequence_cost(seq)
        if task.charge_limit is not None:
            assert counted["charges"] <= task.charge_limit, label
        assert final_ok(task, seq), label
        assert recount(task, seq) == pytest.approx(best, rel=1e-7, abs=tol), label
        # the MILP's circuit state is the circuit's own trajectory for that sequence
        assert np.allclose(sol.state, task.run(seq), atol=1e-5), label
        # and every linearised product stands for w·c(k-1): no switched-off mode moves c
        assert product_residual(lowered, x) <= 1e-5, label


@pytest.mark.parametrize("seed", [2, 3, 10])
def test_quadratic_energy_is_refused(seed):
    task = replace(random_mode_task(seed, 4), objective="energy", sense="minimize",
                   objective_node=None, energy_convention="quadratic")
    for transitions, products in COMBOS:
        with pytest.raises(NotLinearisable) as err:
            lower_modes(task, ModeLoweringOptions(transitions, products))
        msg = str(err.value)
        assert "3.12" in msg and "energy drawn" in msg and "--backend enumerate" in msg
    assert issubclass(NotLinearisable, ValueError)


def test_unknown_formulation_is_an_error():
    with pytest.raises(ValueError, match="unknown mode formulation"):
        lower_modes(seven_mode_task(steps=3), ModeLoweringOptions(products="tight"))


# ------------------------------------------------------------------ bounds soundness
@lru_cache(maxsize=None)
def bounds_case(seed: int, steps: int, guarded: bool):
    task = random_mode_task(seed, steps)
    if guarded:
        task = with_diode_guard(task)
    return task, mode_bounds(task)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 12), steps=st.integers(2, 9), guarded=st.booleans(),
       picks=st.lists(st.integers(0, 10**6), min_size=9, max_size=9))
def test_derived_boxes_contain_every_legal_trajectory(seed, steps, guarded, picks):
    task, b = bounds_case(seed, steps, guarded)
    succ = task.successors()
    prev, c = task.mode_index(task.initial_mode), task.c0.astype(float)
    limit = np.inf if task.charge_limit is None else task.charge_limit
    closings = 0
    for k in range(steps):
        options = [m for m in succ[prev] if task.modes[m].allows(c)
                   and closings + task.closes_supply(prev, m) <= limit]
        if not options:
            break
        m = options[picks[k] % len(options)]
        closings += int(task.closes_supply(prev, m))
        assert m in b.reachable[k]
        tol = 1e-9 * (1.0 + np.abs(c).max())
        assert np.all(c >= b.pre_lo[k, m] - tol) and np.all(c <= b.pre_hi[k, m] + tol)
        q_prev = float(task.capacitances @ c)
        qtol = float(task.capacitances.max()) * tol  # the voltage tolerance as a charge
        assert b.pre_q_lo[k, m] - qtol <= q_prev <= b.pre_q_hi[k, m] + qtol
        c = task.modes[m].apply(c)
        assert b.contains(k, c)
        assert np.all(c >= b.post_lo[k, m] - tol) and np.all(c <= b.post_hi[k, m] + tol)
        q = float(task.capacitances @ c)
        assert b.q_lo[k] - qtol <= q <= b.q_hi[k] + qtol
        prev = m


# ------------------------------------------------------- a too small M cuts the optimum
@lru_cache(maxsize=None)
def storage_task(steps: int = 5):
    """Section 3.3.4's automaton and objective (maximise us(N-1), one supply closing)
    over a short horizon, with the final box centred on charge, hold, transfer, drain:
    the storage then holds 10·(1 + μ) ≈ 18.5 V."""
    task = seven_mode_task(steps=steps)
    seq = [task.mode_index(n) for n in ["w1", "w5", "w3", "w7"] + ["w5"] * (steps - 4)]
    c = task.run(seq)
    load = task.loads[0]
    s = task.free_responses()[0] + task.input_maps()[0] @ c[:, load.node]
    final = (FinalRow(0, float(s[0]), 0.002), FinalRow(1, float(s[1]), 5.0))
    return replace(task, loads=(replace(load, final=final),))


def test_too_small_m_cuts_off_the_optimum_and_derived_bounds_do_not():
    task = storage_task()
    best, best_seq = brute_force(task)
    assert best > 12.0 and task.run(best_seq)[:, 1].max() > 12.0
    small = replace(task, node_bounds=(np.zeros(2), np.array([task.supply, 12.0])))
    assert mode_bounds(small).source == "task.node_bounds"
    assert mode_bounds(small).override_cuts == ("us",)
    assert "may cut off the optimum" in mode_bounds(small).describe()
    assert mode_bounds(task).override_cuts == ()
    for products in ("bigm", "hull"):
        for transitions in MODE_TRANSITIONS:
            opts = ModeLoweringOptions(transitions, products)
            _, sol, _, value = solve(task, opts)
            assert value == pytest.approx(best, abs=objective_tolerance(task))
            _, sol_small, _, value_small = solve(small, opts)
            assert sol_small.status.name == "INFEASIBLE" or value_small < best - 1.0
    # every derived M is at least as wide as the optimal trajectory needs
    b = mode_bounds(task)
    traj = task.run(best_seq)
    assert all(b.contains(k, traj[k]) for k in range(task.steps))


# ------------------------------------------------------------- tightness of the bounds
def test_derived_bounds_tighter_than_supply_range_early():
    task = seven_mode_task(steps=6)
    b = mode_bounds(task)
    u, us = 0, 1
    mu = task.modes[task.mode_index("w3")].A[1, 0] * 2 - 1  # (1 + mu)/2 is w3's us <- u
    # initial mode w2 with c0 = 0: nothing has reached the storage in step 0
    assert b.hi[0, us] == 0.0 and b.lo[0, us] == 0.0
    assert b.hi[0, u] == task.supply
    # one exchange from at most 20 V gives at most 10 (1 + mu) < 20 V in step 1
    assert b.hi[1, us] == pytest.approx(10.0 * (1.0 + mu))
    assert b.hi[1, us] < task.supply
    assert np.all(np.diff(b.hi[:, us]) >= -1e-12)  # it only grows, step by step
    assert np.all(b.hi[:, us] < task.supply)
    s = b.summary()
    assert s["nodes"]["us"]["saved_mean"] > 0.0 and s["nodes"]["u"]["naive"] == (0.0, 20.0)
    assert "bounds used (derived" in b.describe()
    # one closing of the supply (charge_limit 1): the stored charge never exceeds C·Vs,
    # so u + us <= Vs and the storage never holds more than one exchange gives it
    assert task.charge_limit == 1
    assert np.allclose(b.q_hi, task.capacitances[0] * task.supply)
    assert np.allclose(b.hi[1:, us], 10.0 * (1.0 + mu))
    unlimited = mode_bounds(replace(task, charge_limit=None))
    assert unlimited.hi[-1, us] > b.hi[-1, us] + 1.0
    # the M of each product at step 1 is the box of c(0) given that mode: us(0) = 0
    assert np.all(b.pre_hi[1, :, us] == 0.0)
    # lowered with derived bounds, the variable bounds of us(0) are [0, 0]; naive: [0, Vs]
    for products, hi0 in (("bigm", 0.0), ("hull", 0.0), ("naive", task.supply)):
        lowered = lower_modes(task, ModeLoweringOptions("edgeflow", products, scale=False))
        c = lowered.layout.circuit_state
        assert lowered.ir.ub[c.index(0, us)] == hi0
        assert lowered.layout.bounds is not None


def test_graph_limits_reachable_modes():
    """A mode graph where storage can only be reached through w3 after a charge:
    us stays 0 until step 1 and w3 is not reachable at step 0."""
    import networkx as nx

    task = seven_mode_task(steps=4)
    g = nx.DiGraph()
    g.add_edges_from([("w2", "w2"), ("w2", "w1"), ("w1", "w1"), ("w1", "w3"), ("w3", "w5"),
                      ("w5", "w5"), ("w5", "w7"), ("w7", "w7")])
    g.add_nodes_from(task.mode_names)
    task = replace(task, graph=g)
    b = mode_bounds(task)
    names = lambda k: {task.mode_names[m] for m in b.reachable[k]}
    assert names(0) == {"w1", "w2"} and names(1) == {"w1", "w2", "w3"}
    assert b.hi[0, 1] == 0.0 and b.hi[1, 1] > 0.0
    lowered = lower_modes(replace(task, objective="switches", sense="minimize",
                                  objective_node=None, loads=()),
                          ModeLoweringOptions("pairwise", "hull", scale=False))
    w = lowered.layout.indicators
    assert lowered.ir.ub[w.index(0, task.mode_index("w3"))] == 0.0
    assert lowered.ir.ub[w.index(1, task.mode_index("w3"))] == 1.0

"""Each reformulation pass of the one chain (pzc.lower), on both kinds of switched task
where it applies: what it adds, and that it adds only that.

Finite-state tasks (a level circuit, thesis Case 1) come from ``brute.make_task``;
circuits with a continuous state (Case 2) from ``mode_tasks``. What is proved here, besides each pass's rows:
  * a legal sequence is a point of the lowered model, on both kinds and both transition
    formulations, with the sequence's own energy, switch count and supply closings;
  * the energy's state part W_b·terms(c(k-1)) folds into the edge constants on a
    finite-state task (optimum = brute force, c0 off the initial mode's value included);
  * every circuit formulation (pairwise / edge flow × hull / big-M from derived bounds /
    naive Vmin-Vmax big-M) reaches brute force's optimum on small random instances, and
    the decoded mode sequence is legal, within the charge limit and the final box, and
    its independent recount (SwitchedTask.run / sequence_cost) has that optimum;
  * the quadratic supply energy of eq 3.12 on a circuit is refused with NotLinearisable;
  * the derived interval bounds contain every reachable circuit state (hypothesis);
  * a too small M (task.node_bounds) cuts the optimum off, the derived bounds never do;
  * the derived bounds are strictly tighter than [0, Vs] where the graph allows.
"""
from __future__ import annotations

import itertools
from dataclasses import replace
from functools import lru_cache

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from brute import _graph, make_task, onoff_graph, simulate
from mode_tasks import brute_force, random_mode_task, seven_mode_task
from pzc.ir import IRModel, VarKind
from pzc.lower import LoweringOptions, NotLinearisable, default_chain, lower
from pzc.lower.chain import Chain, Lowered, NotAccepted
from pzc.lower.driver import product_residual, start
from pzc.lower.options import PRODUCTS, TRANSITIONS
from pzc.lower.passes.dynamics import CondensedDynamics, SparseDynamics
from pzc.lower.passes.final_box import FinalBox
from pzc.lower.passes.initial_state import InitialState
from pzc.lower.passes.mode_indicators import ModeIndicators
from pzc.lower.passes.transitions_edgeflow import EdgeFlow
from pzc.lower.passes.transitions_pairwise import PairwiseExclusion, TransitionIndicators
from pzc.solvers import SolveOptions, get_backend
from pzc.task.bounds import mode_bounds
from pzc.task.plant import FinalRow
from pzc.task.switched import Mode

COMBOS = [(t, p) for t in TRANSITIONS for p in PRODUCTS]
HIGHS = get_backend("highs")


def level(steps, final, **kw):
    """A finite-state task on the Table 2.1 system (brute.make_task's level circuit)."""
    return make_task(steps, final, **kw)


def run(task, *passes) -> Lowered:
    """The passes applied in order to the chain's start for ``task``."""
    return Chain(passes).lower(start(task))


# ====================================================== indicators, transitions (levels)
def chain_graph():
    """off -> mid -> on (charges), on -> off (drain): 'on' needs two steps."""
    return _graph({"off": 0.0, "mid": 10.0, "on": 20.0},
                  [("off", "mid", "charge"), ("mid", "on", "charge"), ("on", "off", "drain")], 1e-4)


def test_level_indicators_one_hot_and_reachability_fixing():
    task = level(3, [(0, 0.0, 1.0)], graph=chain_graph())
    out = run(task, ModeIndicators(True))
    z = out.layout.indicators
    assert z.shape == (3, 3) and out.ir.n_rows == 3
    assert np.all(out.ir.kinds == VarKind.BINARY)
    ub = out.ir.ub.reshape(3, 3)  # levels sorted by voltage: off, mid, on
    assert ub[0].tolist() == [1.0, 1.0, 0.0]  # 'on' is two switch actions away
    assert ub[1].tolist() == [1.0, 1.0, 1.0]
    assert out.ir.A.toarray().sum(axis=1).tolist() == [3.0, 3.0, 3.0]


def test_passes_do_not_change_their_input():
    task = level(4, [(0, 0.1, 0.05)])
    before = run(task, ModeIndicators(True))
    snapshot = (before.ir.n_vars, before.ir.n_rows, before.ir.A.nnz, before.layout)
    EdgeFlow(True).apply(before)
    assert (before.ir.n_vars, before.ir.n_rows, before.ir.A.nnz) == snapshot[:3]
    assert before.layout is snapshot[3] and before.layout.edge_block is None


def test_pairwise_exclusion_rows_for_each_forbidden_pair():
    task = level(4, [(0, 0.0, 1.0)], graph=chain_graph())
    lowered = run(task, ModeIndicators(True), PairwiseExclusion(True))
    block = lowered.ir.row_block("exclusion")
    # 3 levels, 6 allowed edges (3 holds + 3 switches) -> 3 forbidden pairs, for k = 1..3
    assert block.shape == (3, 3)
    z = lowered.layout.indicators
    assert lowered.ir.ub[z.index(0, 2)] == 0.0  # off -> on is not an edge


@pytest.mark.parametrize("objective,limit,expected", [
    ("energy", None, [(0, 1)]),          # a drain costs nothing from the supply
    ("switches", None, [(0, 1), (1, 0)]),  # every change counts
    ("energy", 2, [(0, 1)]),              # the charge limit weighs the charge edge only
])
def test_transition_indicators_cover_only_weighted_edges(objective, limit, expected):
    task = level(3, [(0, 0.0, 1.0)], objective=objective, charge_limit=limit)
    out = run(task, ModeIndicators(True), PairwiseExclusion(True), TransitionIndicators())
    assert [(a, b) for a, b, _ in out.layout.edges] == expected
    assert out.layout.edge_block.shape == (3, len(expected))


def test_edge_flow_conservation_rows():
    task = level(5, [(0, 0.0, 1.0)])
    out = run(task, ModeIndicators(True), EdgeFlow(True))
    assert out.layout.edge_block.shape == (5, 4)  # 2 holds + 2 switches
    flow = out.ir.row_block("flow")
    lo = out.ir.row_lo[flow.slice].reshape(5, 2, 2)
    assert lo[0, 0].tolist() == [1.0, 0.0]  # leave the initial level 'off' at step 0
    assert np.all(lo[1:] == 0.0)


@pytest.mark.parametrize("dynamics", [CondensedDynamics, SparseDynamics])
def test_final_box_rows_reproduce_simulation(dynamics):
    """The final-box row applied to a fixed sequence gives the simulated final state."""
    task = level(6, [(0, 0.1, 0.05), (1, 0.0, 30.0)], x0=[0.01, -3.0])
    lowered = run(task, ModeIndicators(True), EdgeFlow(True), dynamics(), InitialState(), FinalBox(True))
    seq = [0, 1, 1, 0, 1, 0]
    x = np.zeros(lowered.ir.n_vars)
    z = lowered.layout.indicators
    for k, l in enumerate(seq):
        x[z.index(k, l)] = 1.0
    if lowered.layout.plant_states is not None:  # fill the state columns by the recursion
        (load,) = task.actuators
        xs, xb = np.array(load.x0, float), lowered.layout.plant_states
        for k, l in enumerate(seq):
            xs = load.plant.A @ xs + load.plant.B * task.mode_values()[l, 0]
            x[xb.start + 2 * k: xb.start + 2 * k + 2] = xs
        rows = lowered.ir.row_block("dynamics").slice  # the dynamics rows hold
        np.testing.assert_allclose(lowered.ir.A[rows] @ x, lowered.ir.row_lo[rows], atol=1e-9)
    F, f0 = lowered.layout.final_map
    got = F @ x[: F.shape[1]] + f0
    np.testing.assert_allclose(got, simulate(make_task(6, [(0, 0.1, 0.05), (1, 0.0, 30.0)], x0=[0.01, -3.0]), seq), rtol=1e-12, atol=1e-12)
    block = lowered.ir.row_block("final")
    assert block.size == 2


def test_chain_order_and_golden_dump():
    task = level(4, [(0, 0.1, 0.05)], charge_limit=1)
    names = [p.name for p in default_chain(task, LoweringOptions(transitions="edgeflow"))]
    assert names == ["level-indicators", "edge-flow", "condensed-dynamics", "initial-state",
                     "final-box", "energy-objective", "charge-limit", "scaling"]
    dump = lower(task, LoweringOptions(transitions="edgeflow")).ir.dump()
    assert dump.splitlines()[:6] == [
        "model t: 24 vars, 22 rows, sense min",
        "passes: " + ", ".join(names),
        "var z[4, 2] binary [level-indicators]",
        "var f[4, 4] binary [edge-flow]",
        "rows one_level[4] [level-indicators] sum_l z[k,l] = 1",
        "rows flow[4, 2, 2] [edge-flow] out of a at k-1 = z[k-1,a]; into b at k = z[k,b]",
    ]


def test_scaling_makes_rows_unit_and_keeps_the_optimum_mapping():
    task = level(8, [(0, 0.2, 0.05), (1, 0.0, 50.0)], graph=onoff_graph())
    raw = lower(task, LoweringOptions(scale=False)).ir
    scaled = lower(task).ir
    row_max = np.asarray(abs(scaled.A).max(axis=1).todense()).ravel()
    assert np.all((row_max > 0.5) & (row_max <= 2.0))  # power-of-two row scaling
    assert scaled.coefficient_range()["objective"][1] == pytest.approx(1.0, rel=1.0)
    x = np.zeros(raw.n_vars)
    x[: 8 * 2: 2] = 1.0  # all 'off': a point of both models
    xs = x / scaled.scaling.col_scale
    assert scaled.objective_value(xs) * scaled.scaling.obj_scale == pytest.approx(raw.objective_value(x))


# ================================================ each merged pass on both kinds of task
def circuit(steps: int = 4, objective: str = "energy", charge_limit=1):
    """Section 3.3.4's seven-mode circuit in the linear drawn-energy convention."""
    return seven_mode_task(steps=steps, objective=objective, charge_limit=charge_limit,
                           convention="drawn")


def limited_graph(task):
    """The storage only through w3 after a charge: w3 is unreachable at step 0."""
    g = nx.DiGraph()
    g.add_nodes_from(task.mode_names)
    g.add_edges_from([("w2", "w2"), ("w2", "w1"), ("w1", "w1"), ("w1", "w3"), ("w3", "w5"),
                      ("w5", "w5"), ("w5", "w7"), ("w7", "w7"), ("w7", "w2")])
    return replace(task, graph=g)


def point(lowered: Lowered, seq) -> np.ndarray:
    """The unscaled model's columns for a mode sequence: indicators, edge indicators (e
    and f exact), circuit state, products, stay and closing variables."""
    task, layout, ir = lowered.task, lowered.layout, lowered.ir
    x = np.zeros(ir.n_vars)
    w = layout.indicators
    prev = [task.mode_index(task.initial_mode)] + list(seq[:-1])
    for k, m in enumerate(seq):
        x[w.index(k, m)] = 1.0
    if layout.edge_block is not None:
        for j, (a, b, _) in enumerate(layout.edges):
            for k in range(task.steps):
                x[layout.edge_block.index(k, j)] = float(prev[k] == a and seq[k] == b)
    if layout.circuit_state is not None:
        c = task.run(seq)
        x[layout.circuit_state.slice] = c.ravel()
        p = layout.products
        for k in range(1, task.steps):
            for i in range(task.n_nodes):
                x[p.index(k - 1, seq[k], i)] = c[k - 1, i]
    names = [b.name for b in ir.var_blocks]
    if "s" in names:
        s = ir.var_block("s")
        for k in range(task.steps):
            x[s.index(k, seq[k])] = float(prev[k] == seq[k])
    if "closing" in names:
        cl = ir.var_block("closing")
        for k in range(task.steps):
            x[cl.index(k)] = float(task.closes_supply(prev[k], seq[k]))
    return x


def row_violation(ir, x, skip=("final", "scenario_final")) -> float:
    """The largest row violation of x outside the final boxes."""
    ax, worst = ir.A @ x, 0.0
    for block in ir.row_blocks:
        if block.name in skip:
            continue
        r = block.slice
        worst = max(worst, float(np.max(np.maximum(ir.row_lo[r] - ax[r], 0.0), initial=0.0)),
                    float(np.max(np.maximum(ax[r] - ir.row_hi[r], 0.0), initial=0.0)))
    return worst


def test_indicators_refuse_the_other_kind_and_need_bounds_on_circuits():
    levels, modes = level(3, [(0, 0.0, 1.0)]), circuit()
    with pytest.raises(NotAccepted, match="set up for a circuit"):
        run(levels, ModeIndicators(False))
    with pytest.raises(NotAccepted, match="set up for a finite-state task"):
        run(modes, ModeIndicators(True))
    with pytest.raises(NotAccepted, match=r"Layout.bounds \(set by pzc.lower.driver.start\)"):
        Chain([ModeIndicators(False)]).apply(Lowered(modes, IRModel()))
    assert ModeIndicators(True).name == "level-indicators"
    assert ModeIndicators(False).name == "mode-indicators"


def test_circuit_indicators_fix_unreachable_modes_and_pairwise_rows_only_between_reachable():
    task = limited_graph(circuit(steps=4))
    out = run(task, ModeIndicators(False), PairwiseExclusion(False))
    w, reach = out.layout.indicators, mode_bounds(task).reachable
    ub = out.ir.ub[w.slice].reshape(w.shape)
    for k in range(task.steps):
        assert {m for m in range(7) if ub[k, m] == 1.0} == set(reach[k])
    succ = task.successors()
    expected = [(k, a, b) for k in range(1, 4) for a in range(7) for b in range(7)
                if b not in succ[a] and a in reach[k - 1] and b in reach[k]]
    block = out.ir.row_block("exclusion")
    assert block.shape == (len(expected),) and out.ir.var_block("w") is w
    rows = out.ir.A[block.slice]
    for r, (k, a, b) in enumerate(expected):
        assert sorted(rows[r].indices.tolist()) == sorted([w.index(k - 1, a), w.index(k, b)])


def test_circuit_edge_flow_fixes_flows_at_unreachable_ends():
    task = limited_graph(circuit(steps=3))
    out = run(task, ModeIndicators(False), EdgeFlow(False))
    f, reach = out.layout.edge_block, mode_bounds(task).reachable
    ub = out.ir.ub[f.slice].reshape(f.shape)
    init = task.mode_index(task.initial_mode)
    for k in range(3):
        prev = {init} if k == 0 else reach[k - 1]
        for j, (a, b, d) in enumerate(out.layout.edges):
            assert ub[k, j] == float(a in prev and b in reach[k])
            assert set(d) >= {"energy_J", "charges", "switch"}
    assert out.ir.row_block("flow").shape == (2 * 7 * 3,)


@pytest.mark.parametrize("transitions", TRANSITIONS)
@pytest.mark.parametrize("objective", ["energy", "switches"])
@pytest.mark.parametrize("kind", ["levels", "circuit"])
def test_a_legal_sequence_is_a_point_with_its_own_cost_and_closings(kind, objective, transitions):
    """Energy, switches and the charge limit, merged: on both kinds the unscaled IR at a
    legal sequence satisfies every row but the final boxes, its objective is the
    sequence's own cost and the charge row counts its supply closings."""
    if kind == "levels":
        task = level(5, [(0, 0.1, 0.05)], graph=_graph(
            {"off": 0.0, "mid": 10.0, "on": 20.0},
            [("off", "mid", "charge"), ("mid", "on", "charge"), ("on", "off", "drain"),
             ("mid", "off", "drain")], 1e-4), objective=objective, charge_limit=3)
        seqs = [[1, 2, 0, 1, 0], [0, 1, 1, 2, 0], [1, 0, 1, 0, 1]]
    else:
        task = replace(circuit(steps=5, objective=objective, charge_limit=3), sense="minimize",
                       objective_node=None)
        names = [["w1", "w5", "w3", "w7", "w5"], ["w2", "w1", "w3", "w1", "w7"]]
        seqs = [[task.mode_index(n) for n in s] for s in names]
    lowered = lower(task, LoweringOptions(transitions, scale=False))
    charges = lowered.ir.row_block("charges")
    for seq in seqs:
        assert task.legal(seq), seq
        x = point(lowered, seq)
        assert row_violation(lowered.ir, x) <= 1e-9, seq
        cost = task.sequence_cost(seq)
        want = cost["energy_J"] if objective == "energy" else cost["switches"]
        assert lowered.ir.objective_value(x) == pytest.approx(want, rel=1e-12, abs=1e-18)
        assert (lowered.ir.A[charges.slice] @ x)[-1] == pytest.approx(cost["charges"])
    assert lowered.layout.charge_rows


def supplied_levels(c0: float):
    """A finite-state circuit whose supply energy is all state part: 'mid' and 'on' are
    supplied modes (A = 0), the edges carry no constant, c0 may differ from 'off'."""
    task = level(5, [(0, 0.1, 0.05)], graph=_graph({"off": 0.0, "mid": 10.0, "on": 20.0},
                 [("off", "mid", "charge"), ("mid", "on", "charge"), ("off", "on", "charge"),
                  ("on", "off", "drain"), ("mid", "off", "drain")], 1e-4))
    graph = nx.DiGraph(task.graph)
    for _, _, d in graph.edges(data=True):
        d["energy_J"] = 0.0
    supplied = {task.mode_index("mid"), task.mode_index("on")}
    modes = tuple(replace(m, supplied=(0,)) if i in supplied else m for i, m in enumerate(task.modes))
    return replace(task, graph=graph, modes=modes, c0=np.array([c0]),
                   capacitances=np.array([2e-6]))


@pytest.mark.parametrize("c0", [0.0, 5.0])
@pytest.mark.parametrize("transitions", TRANSITIONS)
def test_energy_state_part_folds_into_the_edge_constants_of_a_finite_state_task(c0, transitions):
    task = supplied_levels(c0)
    assert task.is_finite_state and task.energy_weights().any()
    lowered = lower(task, LoweringOptions(transitions))
    sol = lowered.invert(HIGHS.solve(lowered.ir, task, SolveOptions()))
    finals = lambda seq: task.final_signals(seq)
    feasible = [s for s in itertools.product(range(3), repeat=task.steps) if task.legal(s)
                and all(r.lo <= v <= r.hi for r, v in zip(task.loads[0].final, finals(s)))]
    best = min(task.objective_value(s) for s in feasible)
    # the model's value of its sequence is the sequence's energy (folding is exact) ...
    assert sol.objective == pytest.approx(task.objective_value(sol.levels), rel=1e-9)
    # ... and optimal within HiGHS's gap (the holds differ by 1e-11 J of 8e-4 J)
    assert best > 0 and sol.objective == pytest.approx(best, rel=1e-6)


def test_final_box_of_a_circuit_reproduces_the_final_signals():
    task = circuit(steps=5)
    lowered = lower(task, LoweringOptions("edgeflow", scale=False))
    seq = [task.mode_index(n) for n in ["w1", "w5", "w3", "w7", "w5"]]
    block = lowered.ir.row_block("final")
    (load,) = task.loads
    got = lowered.ir.A[block.slice] @ point(lowered, seq) + task.free_response(load)
    np.testing.assert_allclose(got, task.final_signals(seq), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("kind", ["levels", "circuit"])
def test_scenario_loads_get_the_final_rows_on_both_kinds(kind):
    """Robust scenarios are loads: their final rows are the actuator's on their own plant."""
    if kind == "levels":
        task = level(5, [(0, 0.1, 0.05), (1, 0.0, 30.0)])
        seq = [1, 1, 0, 1, 0]
    else:
        task = circuit(steps=5)
        seq = [task.mode_index(n) for n in ["w1", "w5", "w3", "w7", "w5"]]
    (load,) = task.loads
    plant = replace(load.plant, A=load.plant.A * 0.999)
    robust = replace(task, loads=(load, replace(load, name="leg#soft", plant=plant, scenario="soft")))
    lowered = lower(robust, LoweringOptions("edgeflow", scale=False))
    x = point(lowered, seq)
    block = lowered.ir.row_block("scenario_final" if kind == "levels" else "final")
    scenario = robust.scenarios[0]
    values = (lowered.ir.A[block.slice] @ x)[-2:] + robust.free_response(scenario)
    np.testing.assert_allclose(values, robust.final_signals(seq, [scenario]), rtol=1e-10, atol=1e-12)
    assert block.shape == ((1, 2) if kind == "levels" else (4,))
    assert "scenario-box" not in lowered.ir.passes


def test_default_chain_picks_the_passes_by_the_kind_of_task():
    names = lambda task, **o: [p.name for p in default_chain(task, LoweringOptions(**o))]
    assert names(circuit()) == ["mode-indicators", "mode-pairwise-exclusion", "circuit-state",
                                "products-hull", "circuit-update", "mode-final-box",
                                "mode-energy-objective", "mode-charge-limit", "scaling"]
    assert names(level(3, [(0, 0.0, 1.0)], objective="error"), dynamics="sparse", scale=False) == [
        "level-indicators", "pairwise-exclusion", "transition-indicators", "sparse-dynamics",
        "initial-state", "final-box", "error-objective", "charge-limit"]
    assert names(circuit(objective="final"), transitions="edgeflow", products="naive") == [
        "mode-indicators", "mode-edge-flow", "circuit-state", "products-naive", "circuit-update",
        "mode-final-box", "mode-final-objective", "mode-charge-limit", "scaling"]
    with pytest.raises(NotLinearisable, match="objective 'error' has no MILP on a circuit"):
        default_chain(replace(circuit(), objective="error"))


# ============================================ circuits against brute force (Case 2)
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
    lowered = lower(task, options)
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
        lowered, sol, x, value = solve(task, LoweringOptions(transitions, products=products))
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
            lower(task, LoweringOptions(transitions, products=products))
        msg = str(err.value)
        assert "3.12" in msg and "energy drawn" in msg and "--backend enumerate" in msg
    assert issubclass(NotLinearisable, ValueError)


def test_unknown_formulation_is_an_error():
    with pytest.raises(ValueError, match="unknown formulation products='tight'; expected one of hull, bigm, naive"):
        lower(seven_mode_task(steps=3), LoweringOptions(products="tight"))
    with pytest.raises(ValueError, match="unknown formulation dynamics='dense'"):
        lower(level(3, [(0, 0.0, 1.0)]), LoweringOptions(dynamics="dense"))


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
        for transitions in TRANSITIONS:
            opts = LoweringOptions(transitions, products=products)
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
        lowered = lower(task, LoweringOptions("edgeflow", scale=False, products=products))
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
    lowered = lower(replace(task, objective="switches", sense="minimize",
                            objective_node=None, loads=()),
                    LoweringOptions("pairwise", scale=False, products="hull"))
    w = lowered.layout.indicators
    assert lowered.ir.ub[w.index(0, task.mode_index("w3"))] == 0.0
    assert lowered.ir.ub[w.index(1, task.mode_index("w3"))] == 1.0

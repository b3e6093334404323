"""Each reformulation pass on a small model: what it adds, and that it adds only that."""
from __future__ import annotations

import numpy as np
import pytest

from brute import _graph, make_task, onoff_graph, simulate
from pzc.lower.levels import LoweringOptions, lower, pass_chain
from pzc.lower.chain import Chain, Lowered
from pzc.lower.passes.dynamics import CondensedDynamics, SparseDynamics
from pzc.lower.passes.final_box import FinalBox
from pzc.lower.passes.initial_state import InitialState
from pzc.lower.passes.level_indicators import LevelIndicators
from pzc.lower.passes.transitions_edgeflow import EdgeFlow
from pzc.lower.passes.transitions_pairwise import PairwiseExclusion, TransitionIndicators
from pzc.ir import IRModel, VarKind


def chain_graph():
    """off -> mid -> on (charges), on -> off (drain): 'on' needs two steps."""
    return _graph({"off": 0.0, "mid": 10.0, "on": 20.0},
                  [("off", "mid", "charge"), ("mid", "on", "charge"), ("on", "off", "drain")], 1e-4)


def start(task) -> Lowered:
    return Lowered(task, IRModel(name=task.name))


def run(task, *passes) -> Lowered:
    """The passes applied in order to an empty model of ``task``."""
    return Chain(passes).lower(start(task))


def test_level_indicators_one_hot_and_reachability_fixing():
    task = make_task(3, [(0, 0.0, 1.0)], graph=chain_graph())
    out = run(task, LevelIndicators())
    z = out.layout.indicators
    assert z.shape == (3, 3) and out.ir.n_rows == 3
    assert np.all(out.ir.kinds == VarKind.BINARY)
    ub = out.ir.ub.reshape(3, 3)  # levels sorted by voltage: off, mid, on
    assert ub[0].tolist() == [1.0, 1.0, 0.0]  # 'on' is two switch actions away
    assert ub[1].tolist() == [1.0, 1.0, 1.0]
    assert out.ir.A.toarray().sum(axis=1).tolist() == [3.0, 3.0, 3.0]


def test_passes_do_not_change_their_input():
    task = make_task(4, [(0, 0.1, 0.05)])
    before = run(task, LevelIndicators())
    snapshot = (before.ir.n_vars, before.ir.n_rows, before.ir.A.nnz, before.layout)
    EdgeFlow().apply(before)
    assert (before.ir.n_vars, before.ir.n_rows, before.ir.A.nnz) == snapshot[:3]
    assert before.layout is snapshot[3] and before.layout.edge_block is None


def test_pairwise_exclusion_rows_for_each_forbidden_pair():
    task = make_task(4, [(0, 0.0, 1.0)], graph=chain_graph())
    lowered = run(task, LevelIndicators(), PairwiseExclusion())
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
    task = make_task(3, [(0, 0.0, 1.0)], objective=objective, charge_limit=limit)
    out = run(task, LevelIndicators(), PairwiseExclusion(), TransitionIndicators())
    assert [(a, b) for a, b, _ in out.layout.edges] == expected
    assert out.layout.edge_block.shape == (3, len(expected))


def test_edge_flow_conservation_rows():
    task = make_task(5, [(0, 0.0, 1.0)])
    out = run(task, LevelIndicators(), EdgeFlow())
    assert out.layout.edge_block.shape == (5, 4)  # 2 holds + 2 switches
    flow = out.ir.row_block("flow")
    lo = out.ir.row_lo[flow.slice].reshape(5, 2, 2)
    assert lo[0, 0].tolist() == [1.0, 0.0]  # leave the initial level 'off' at step 0
    assert np.all(lo[1:] == 0.0)


@pytest.mark.parametrize("dynamics", [CondensedDynamics, SparseDynamics])
def test_final_box_rows_reproduce_simulation(dynamics):
    """The final-box row applied to a fixed sequence gives the simulated final state."""
    task = make_task(6, [(0, 0.1, 0.05), (1, 0.0, 30.0)], x0=[0.01, -3.0])
    lowered = run(task, LevelIndicators(), EdgeFlow(), dynamics(), InitialState(), FinalBox())
    seq = [0, 1, 1, 0, 1, 0]
    x = np.zeros(lowered.ir.n_vars)
    z = lowered.layout.indicators
    for k, l in enumerate(seq):
        x[z.index(k, l)] = 1.0
    if lowered.layout.plant_states is not None:  # fill the state columns by the recursion
        xs, xb = np.array(task.x0, float), lowered.layout.plant_states
        for k, l in enumerate(seq):
            xs = task.plant.A @ xs + task.plant.B * task.voltages[l]
            x[xb.start + 2 * k: xb.start + 2 * k + 2] = xs
        rows = lowered.ir.row_block("dynamics").slice  # the dynamics rows hold
        np.testing.assert_allclose(lowered.ir.A[rows] @ x, lowered.ir.row_lo[rows], atol=1e-9)
    F, f0 = lowered.layout.final_map
    got = F @ x[: F.shape[1]] + f0
    np.testing.assert_allclose(got, simulate(task, seq), rtol=1e-12, atol=1e-12)
    block = lowered.ir.row_block("final")
    assert block.size == 2


def test_chain_order_and_golden_dump():
    task = make_task(4, [(0, 0.1, 0.05)], charge_limit=1)
    names = [p.name for p in pass_chain(task, LoweringOptions(transitions="edgeflow"))]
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
    task = make_task(8, [(0, 0.2, 0.05), (1, 0.0, 50.0)], graph=onoff_graph())
    raw = lower(task, LoweringOptions(scale=False)).ir
    scaled = lower(task).ir
    row_max = np.asarray(abs(scaled.A).max(axis=1).todense()).ravel()
    assert np.all((row_max > 0.5) & (row_max <= 2.0))  # power-of-two row scaling
    assert scaled.coefficient_range()["objective"][1] == pytest.approx(1.0, rel=1.0)
    x = np.zeros(raw.n_vars)
    x[: 8 * 2: 2] = 1.0  # all 'off': a point of both models
    xs = x / scaled.scaling.col_scale
    assert scaled.objective_value(xs) * scaled.scaling.obj_scale == pytest.approx(raw.objective_value(x))

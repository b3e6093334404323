"""A level circuit is a switched task with constant modes (A_m = 0, b_m = V_l).

For every example task on a level circuit, the switched task of
:func:`pzc.task.from_levels.from_discrete` must give the same sequence costs, final
signals and legality as the level task it came from, on random sequences (legal and
not), and converting back must lower to the same IR text.
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import EXAMPLES
from pzc.analysis.simulate import sequence_cost
from pzc.pipeline import load
from pzc.ir.text import to_text
from pzc.lower.levels import lower  # bridge: goes with DiscreteTask
from pzc.semantic import model
from pzc.task.from_levels import as_discrete, from_discrete, level_discrete_task
from pzc.task.plant import Scenario


def level_tasks():
    out = []
    for path in sorted(EXAMPLES.glob("*.pzs")):
        spec = load(path)
        for t in spec.tasks.values():
            if not isinstance(spec.circuits[t.circuit], model.ModeCircuit) and t.robust is None:
                out.append(pytest.param(spec, t, id=f"{path.stem}.{t.name}"))
    return out


def random_walks(d, rng, count=40):
    """Random sequences that follow the automaton, plus as many that need not."""
    pos = {lv: i for i, lv in enumerate(d.levels)}
    succ = {i: [pos[b] for b in d.graph.successors(lv)] for lv, i in pos.items()}
    walks = []
    for _ in range(count):
        k, seq = pos[d.initial_level], []
        for _ in range(d.steps):
            k = int(rng.choice(succ[k]))
            seq.append(k)
        walks.append(np.array(seq))
        walks.append(rng.integers(0, len(d.levels), d.steps))
    return walks


@pytest.mark.parametrize("spec,task", level_tasks())
def test_switched_task_costs_and_signals_match_the_level_task(spec, task):
    d = level_discrete_task(spec, task)
    sw = from_discrete(d)
    assert sw.is_finite_state and sw.mode_names == d.levels
    np.testing.assert_array_equal(sw.mode_values()[:, 0], d.voltages)
    phi, free = d.input_map(), d.free_response()
    rows = [r.signal for r in d.final]
    for seq in random_walks(d, np.random.default_rng(0)):
        old = sequence_cost(d, seq)
        assert sw.legal(seq) == old.legal
        if not old.legal:
            continue
        new = sw.sequence_cost(seq)
        assert new["energy_J"] == pytest.approx(old.energy_J, rel=1e-12, abs=1e-18)
        assert (new["charges"], new["switches"]) == (old.charges, old.switches)
        signals = free + phi @ d.voltages[seq]
        np.testing.assert_allclose(sw.final_signals(seq), signals[rows], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("spec,task", level_tasks()[:6])
def test_converting_back_lowers_to_the_same_ir(spec, task):
    d = level_discrete_task(spec, task)
    d = d.__class__(**{**d.__dict__, "scenarios": (Scenario(d.plant, d.x0 * 0.5, "half"),)})
    back = as_discrete(from_discrete(d))
    assert to_text(lower(back).ir) == to_text(lower(d).ir)
    assert from_discrete(d).scenarios[0].scenario == "half"

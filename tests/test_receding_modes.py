"""Receding-horizon closed loop on a Case-2 circuit (thesis 3.3.5, `pzc simulate`)."""
from __future__ import annotations

import itertools
import json
import sys

import numpy as np
import pytest

import pzc
from conftest import EXAMPLES, ROOT, run_cli
from pzc.analysis.receding import Disturbance, RecedingInfeasible
from pzc.analysis.receding_modes import (ModeStepSolver, mechanics, min_error_tail, retarget,
                                         run_receding_modes, violations, final_signals)
from pzc.analysis.receding_modes_text import ModeTextStepSolver
from pzc.analysis.receding_report import render_text
from pzc.solvers.dp_circuit import solve_circuit
from pzc.cli import main

SPEC = EXAMPLES / "receding_recovery.pzs"


@pytest.fixture(scope="module")
def compiled():
    return pzc.build(pzc.load(SPEC))


@pytest.fixture(scope="module")
def minus10(compiled):
    return run_receding_modes(compiled, Disturbance(offset_V=-10.0))


def test_zero_disturbance_closed_loop_is_the_open_loop(compiled):
    r = run_receding_modes(compiled, Disturbance())
    assert np.array_equal(r.closed.levels, r.open.levels)
    assert r.closed.final == r.open.final and r.fallbacks == []
    assert np.array_equal(r.closed_nodes, r.open_nodes)
    # the open loop is the certified optimum of the nominal task (3.3.4's objective)
    exact = solve_circuit(compiled.discrete)
    assert np.array_equal(r.open.levels, exact.levels)
    assert r.open_nodes[-1, 1] == pytest.approx(exact.objective, abs=1e-9)  # us = 18.5447 V
    assert r.open_nodes[-1, 1] == pytest.approx(18.5447, abs=1e-4)
    # the loop's mechanics agree with the task's condensed map (eq 2.7)
    s = final_signals(compiled.discrete, r.open.levels)
    assert np.allclose(s, [r.nominal_final["theta"], r.nominal_final["omega"]], rtol=1e-9)
    assert r.open.ok and r.closed.ok and len(r.solves) == 20
    assert r.closed.charges == 1 and r.closed.energy_J == pytest.approx(400e-9, rel=1e-9)


@pytest.mark.parametrize("offset, open_th, closed_th, closed_om, closed_us", [
    (2.0, 0.127701, 0.108146, 21.185771, 18.544679),
    (-4.0, 0.059839, 0.091092, 15.605390, 1.181619),  # recovered charge spent on the motion
])
def test_offsets_closed_loop_ends_closer(compiled, offset, open_th, closed_th, closed_om, closed_us):
    r = run_receding_modes(compiled, Disturbance(offset_V=offset))
    assert r.open.final["theta"] == pytest.approx(open_th, abs=1e-4)
    assert r.closed.final["theta"] == pytest.approx(closed_th, abs=1e-4)
    assert r.closed.final["omega"] == pytest.approx(closed_om, abs=1e-4)
    assert r.closed_nodes[-1, 1] == pytest.approx(closed_us, abs=1e-4)
    assert abs(r.closed.final["theta"] - 0.1) < abs(r.open.final["theta"] - 0.1)
    assert not r.open.ok and r.closed.ok and r.fallbacks == []
    assert r.closed.charges == 1  # the charge limit holds over the whole closed loop
    # the mechanics see the actuator voltage plus the offset; the circuit is undisturbed
    task, mech = compiled.discrete, mechanics(compiled.discrete)
    assert np.allclose(r.closed_nodes[1:], task.run(r.closed.levels))
    xs = r.closed.states
    for k in range(r.steps):
        u = r.closed_nodes[k + 1, 0]
        assert r.closed.input_V[k] == u
        assert np.allclose(xs[k + 1], mech.A @ xs[k] + mech.B[:, 0] * (u + offset))


def test_reuse_takes_the_decisions_of_rebuilding_from_text(compiled):
    dist = Disturbance(offset_V=-4.0)
    a = run_receding_modes(compiled, dist)
    b = run_receding_modes(compiled, dist, solver=ModeTextStepSolver(compiled))
    assert np.array_equal(a.closed.levels, b.closed.levels)
    assert [s.status for s in a.solves] == [s.status for s in b.solves]
    # and the re-targeted task is the rebuilt one, at a step with a charge used
    k, task, mech = 12, compiled.discrete, mechanics(compiled.discrete)
    past, c = list(a.closed.levels[:k]), a.closed_nodes[k]
    x = a.closed.states[k]
    mine = retarget(task, past, c, x, mech)
    text = ModeTextStepSolver(compiled).remaining(past, c, x)
    assert (mine.steps, mine.initial_mode, mine.charge_limit) == (text.steps, text.initial_mode,
                                                                  text.charge_limit) == (8, "w1", 0)
    assert np.allclose(mine.c0, text.c0) and np.allclose(mine.loads[0].x0, text.loads[0].x0)


def test_unreachable_box_falls_back_to_minimum_final_error(compiled, minus10):
    r = minus10
    assert r.fallbacks == list(range(10, 20)) and not r.closed.ok
    assert all(s.reason and s.status == "fallback" for s in r.solves if s.fallback)
    assert r.open.final["theta"] == pytest.approx(-0.008023, abs=1e-4)
    assert r.closed.final["theta"] == pytest.approx(0.078816, abs=1e-4)
    assert "fallback (minimum final error) at step(s) 10, 11" in render_text(r)
    # at a fallback step with 5 steps left, no legal continuation (graph, charge limit)
    # predicts a smaller position error than the fallback's, and none meets every box
    task, mech, k = compiled.discrete, mechanics(compiled.discrete), 15
    sub = retarget(task, list(r.closed.levels[:k]), r.closed_nodes[k], r.closed.states[k], mech)
    tail, viol, _ = min_error_tail(sub, r.closed.levels[k:])
    tails = [t for t in itertools.product(range(len(task.modes)), repeat=sub.steps)
             if sub.legal(t) and sub.sequence_cost(t)["charges"] <= sub.charge_limit]
    errors = np.array([violations(sub, t) for t in tails])
    tol = sub.loads[0].final[0].tolerance
    assert viol[0] == pytest.approx(errors[:, 0].min(), abs=2e-4 * tol)
    assert np.all(errors.max(axis=1) > 0)
    assert np.array_equal(tail, r.closed.levels[k:])  # the loop applied that plan


def test_noise_is_seeded_and_reaches_the_mechanics_only(compiled):
    d = Disturbance(noise_std=(1e-3, 1.0), seed=3)
    a, b = run_receding_modes(compiled, d), run_receding_modes(compiled, d)
    assert np.array_equal(a.closed.states, b.closed.states)
    c = run_receding_modes(compiled, Disturbance(noise_std=(1e-3, 1.0), seed=4))
    assert not np.array_equal(a.open.states, c.open.states)
    assert np.array_equal(a.open_nodes, c.open_nodes)  # the circuit is not disturbed


def test_infeasible_nominal_and_refusals(compiled):
    bad = pzc.build(pzc.loads(SPEC.read_text().replace("theta 0.1 rad", "theta 2 rad")))
    with pytest.raises(RecedingInfeasible):
        run_receding_modes(bad, Disturbance(offset_V=2.0))
    with pytest.raises(ValueError, match="nodes and modes"):
        ModeStepSolver(pzc.build(pzc.load(EXAMPLES / "receding.pzs")))


# ------------------------------------------------------------------------------- CLI
def _cli(*args):
    return run_cli("simulate", SPEC, *args)


def test_cli_json_has_open_and_closed_final_states():
    code, out, err = _cli("--offset", "2V", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["open"]["final"]["theta"] == pytest.approx(0.127701, abs=1e-4)
    assert doc["closed"]["final"]["theta"] == pytest.approx(0.108146, abs=1e-4)
    assert doc["open"]["ok"] is False and doc["closed"]["ok"] is True
    assert len(doc["closed"]["states"]) == 21 and len(doc["solves"]) == 20
    assert doc["disturbance"]["offset_V"] == 2.0 and doc["fallbacks"] == []
    assert doc["circuit"]["nodes"] == ["u", "us"]
    assert doc["circuit"]["closed_final"]["us"] == pytest.approx(18.544679, abs=1e-4)
    assert doc["open"]["sequence"][:2] == ["w2", "w2"]


def test_cli_spec_disturbance_noise_and_plot(tmp_path):
    png = tmp_path / "rh.png"
    code, out, err = _cli("--task", "minus4", "--plot", png)
    assert code == 0, err
    assert "offset -4 V" in out and "us = 1.18162 V" in out
    assert png.stat().st_size > 0


def test_cli_noise_on_the_mechanical_signals(capsys):
    code = main(["simulate", str(SPEC), "--noise", "0.001rad,1rad/s", "--seed", "3", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == (0 if doc["closed"]["ok"] else 1)
    assert doc["disturbance"]["noise_std"] == [0.001, 1.0] and doc["disturbance"]["seed"] == 3
    assert main(["simulate", str(SPEC), "--noise", "0.001rad"]) == 2  # one per signal
    assert "theta [rad], omega [rad/s]" in capsys.readouterr().err


@pytest.mark.slow
def test_benchmark_case2_loop_same_decisions(capsys):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import receding_reuse

    out = receding_reuse.main(["--quick", "--case", "modes"])
    assert out["disagreements"] == 0 and out["modes"]["resolves"] == 20
    assert "receding_recovery.pzs (modes)" in capsys.readouterr().out


@pytest.mark.slow
def test_two_actuators_share_the_offset_and_the_loop_runs():
    # section 3.3.6's circuit: both actuators' mechanics are measured, the offset
    # reaches both, and the report names the signals per actuator
    c = pzc.build(pzc.load(EXAMPLES / "two_actuators.pzs"), "coordinated")
    r = run_receding_modes(c, Disturbance())
    assert np.array_equal(r.closed.levels, r.open.levels) and r.closed.ok
    assert set(r.boxes) == {"leg1.theta", "leg1.omega", "leg2.theta", "leg2.omega"}

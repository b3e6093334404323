"""Receding-horizon closed loop (thesis 2.5.3 / 3.3.5, `pzc simulate`), one loop for both
kinds of circuit: fixed levels (examples/receding.pzs, re-solved by row shifts of one
MILP) and a circuit with a state (examples/receding_recovery.pzs, the exact DP on the
re-targeted task). Tests of one property are parametrised over both."""
from __future__ import annotations

import itertools
import json
import sys

import numpy as np
import pytest

import pzc
from conftest import EXAMPLES, ROOT, run_cli
from pzc.analysis.receding import (Disturbance, RecedingInfeasible, mechanics, run_receding,
                                   step_solver)
from pzc.analysis.receding.loop import circuit_run, plant_run
from pzc.analysis.receding.rebuild import TextStepSolver, remaining_source
from pzc.analysis.receding.report import render_text
from pzc.analysis.receding.resolve_dp import RetargetSolver, min_error_tail, retarget, violations
from pzc.analysis.receding.resolve_ir import RowShiftSolver, receding_model, step_model
from pzc.cli import main
from pzc.lower import LoweringOptions
from pzc.solvers.dp_circuit import solve_circuit

LEVELS = EXAMPLES / "receding.pzs"
MODES = EXAMPLES / "receding_recovery.pzs"
TEXT = LEVELS.read_text()
#: per kind: spec, the position signal, its target, the number of steps
KINDS = {"levels": (LEVELS, "y", 22), "modes": (MODES, "theta", 20)}


@pytest.fixture(scope="module")
def built():
    return {kind: pzc.build(pzc.load(spec)) for kind, (spec, _, _) in KINDS.items()}


@pytest.fixture(scope="module")
def minus10(built):
    return run_receding(built["modes"], Disturbance(offset_V=-10.0))


# ------------------------------------------------------------------------ both kinds
@pytest.mark.parametrize("kind", KINDS)
def test_zero_disturbance_closed_loop_is_the_open_loop(built, kind):
    compiled, (spec, signal, steps) = built[kind], KINDS[kind]
    r = run_receding(compiled, Disturbance())
    assert np.array_equal(r.closed.levels, r.open.levels)
    assert r.closed.final == r.open.final and r.fallbacks == []
    assert r.open.ok and r.closed.ok and len(r.solves) == steps
    task = compiled.switched
    # the loop's mechanics agree with the task's condensed map (eq 2.7)
    s = task.final_signals(r.open.levels)
    assert np.allclose(s, [r.nominal_final[n] for n in r.boxes], rtol=1e-9)
    if kind == "levels":  # the open loop is the compiled optimum
        nominal = pzc.compile(pzc.load(spec))
        assert r.open.energy_J == pytest.approx(nominal.energy_J, rel=1e-12)
        assert r.open.final["y"] == pytest.approx(nominal.final["y"], abs=1e-6)
        assert r.node_names == () and "circuit" not in r.to_dict()
        # zero noise with a seed is no noise
        z = run_receding(compiled, Disturbance(noise_std=(0.0, 0.0), seed=1))
        assert np.array_equal(z.closed.levels, r.closed.levels)
    else:  # the certified optimum of the nominal task (3.3.4's objective)
        assert np.array_equal(r.closed_nodes, r.open_nodes)
        exact = solve_circuit(compiled.switched)
        assert np.array_equal(r.open.levels, exact.levels)
        assert r.open_nodes[-1, 1] == pytest.approx(exact.objective, abs=1e-9)  # us = 18.5447 V
        assert r.open_nodes[-1, 1] == pytest.approx(18.5447, abs=1e-4)
        assert r.closed.charges == 1 and r.closed.energy_J == pytest.approx(400e-9, rel=1e-9)


@pytest.mark.parametrize("kind, offset, open_s, closed_s, fallbacks, extra", [
    ("levels", 2.0, 0.1196, 0.1003, [], {}),            # independent check: 0.1196 / 0.1003
    ("levels", -4.0, 0.0581, 0.0918, [15, 16, 17], {}),  # independent check: 0.0581 / 0.0853 (see docs)
    ("modes", 2.0, 0.127701, 0.108146, [], {"omega": 21.185771, "us": 18.544679}),
    ("modes", -4.0, 0.059839, 0.091092, [], {"omega": 15.605390, "us": 1.181619}),  # recovered charge spent on the motion
])
def test_offsets_closed_loop_ends_inside(built, kind, offset, open_s, closed_s, fallbacks, extra):
    compiled, (_, signal, _) = built[kind], KINDS[kind]
    r = run_receding(compiled, Disturbance(offset_V=offset))
    tol = 5e-5 if kind == "levels" else 1e-4
    assert r.open.final[signal] == pytest.approx(open_s, abs=tol)
    assert r.closed.final[signal] == pytest.approx(closed_s, abs=tol)
    if "omega" in extra:
        assert r.closed.final["omega"] == pytest.approx(extra["omega"], abs=1e-4)
        assert r.closed_nodes[-1, 1] == pytest.approx(extra["us"], abs=1e-4)
        assert abs(r.closed.final[signal] - 0.1) < abs(r.open.final[signal] - 0.1)
    assert r.fallbacks == fallbacks
    assert not r.open.ok and r.closed.ok
    assert r.closed.charges == 1 and r.open.charges == 1  # the charge limit holds over the loop
    # the mechanics see the node voltage plus the offset; the circuit is undisturbed
    task, mech = compiled.switched, mechanics(compiled.switched)
    c = circuit_run(task, r.closed.levels)
    assert np.allclose(c[1:], task.run(r.closed.levels))
    xs = r.closed.states
    for k in range(r.steps):
        assert r.closed.input_V[k] == c[k + 1, 0]
        assert np.allclose(xs[k + 1], mech.A @ xs[k] + mech.B[:, 0] * (r.closed.input_V[k] + offset))


def _levels_spec(extra: str, circuit_initial: bool = False):
    text = TEXT.replace("    minimize energy", "    minimize energy\n" + extra)
    if circuit_initial:
        text = text.replace("    on  -> off  drain", "    on  -> off  drain\n    initial off")
    return pzc.loads(text, "receding_variant.pzs")


@pytest.mark.parametrize("kind, extra, initial", [
    ("levels", "", False), ("levels", "    limit charges 1", True), ("modes", "", False)])
def test_reuse_takes_the_decisions_of_rebuilding_from_text_at_every_step(built, kind, extra, initial):
    compiled = built[kind] if kind == "modes" else pzc.build(_levels_spec(extra, initial))
    reuse, text = step_solver(compiled), TextStepSolver(compiled)
    task = compiled.switched
    dist = Disturbance(offset_V=-4.0)
    r = run_receding(compiled, dist, solver=reuse)
    c, xs = circuit_run(task, r.closed.levels), r.closed.states
    past, plan = [], None
    for k in range(r.steps):  # the reused re-solve vs the rebuilt one, plan by plan
        a = reuse.solve(past, c[k], xs[k], plan)
        b = text.solve(past, c[k], xs[k], plan)
        assert np.array_equal(a[0], b[0]), k
        assert a[1:3] == b[1:3]  # the same status; both fall back, or neither
        past.append(int(r.closed.levels[k]))
        plan = a[0]
    assert past == list(r.closed.levels)
    # and the whole loop with the text solver
    t = run_receding(compiled, dist, solver=TextStepSolver(compiled))
    assert np.array_equal(t.closed.levels, r.closed.levels)


@pytest.mark.parametrize("kind, seed", [("levels", 7), ("modes", 3)])
def test_noise_is_seeded_and_reaches_the_mechanics_only(built, kind, seed):
    compiled = built[kind]
    d = Disturbance(noise_std=(1e-3, 1.0), seed=seed)
    a, b = run_receding(compiled, d), run_receding(compiled, d)
    assert np.array_equal(a.closed.states, b.closed.states)
    assert np.array_equal(a.open.states, b.open.states)
    c = run_receding(compiled, Disturbance(noise_std=(1e-3, 1.0), seed=seed + 1))
    assert not np.array_equal(a.open.states, c.open.states)
    if kind == "modes":
        assert np.array_equal(a.open_nodes, c.open_nodes)  # the circuit is not disturbed


@pytest.mark.parametrize("kind, old, new", [("levels", "0.1 rad +- 0.01 rad", "2 rad +- 0.01 rad"),
                                            ("modes", "theta 0.1 rad", "theta 2 rad")])
def test_infeasible_nominal_raises(kind, old, new):
    bad = pzc.build(pzc.loads(KINDS[kind][0].read_text().replace(old, new)))
    with pytest.raises(RecedingInfeasible):
        run_receding(bad, Disturbance(offset_V=2.0))


def test_step_solver_is_chosen_by_capability(built):
    assert isinstance(step_solver(built["levels"]), RowShiftSolver)
    assert isinstance(step_solver(built["levels"], "pyomo"), RowShiftSolver)
    assert isinstance(step_solver(built["modes"]), RetargetSolver)
    with pytest.raises(ValueError, match="fixed levels.*exact back end.*\\(highs, pyomo, cvxpy\\), not 'osqp'"):
        step_solver(built["levels"], "osqp")
    with pytest.raises(ValueError, match="exact mode DP \\(enumerate\\), not 'highs'"):
        step_solver(built["modes"], "highs")
    with pytest.raises(ValueError, match="fixed levels"):
        step_solver(built["levels"], "enumerate")
    with pytest.raises(ValueError, match="condensed"):
        receding_model(pzc.build(pzc.load(LEVELS), options=LoweringOptions(dynamics="sparse")))
    with pytest.raises(ValueError, match="fixed levels"):
        receding_model(pzc.build(pzc.load(EXAMPLES / "recovery_dynamic.pzs"), "dynamic"))
    with pytest.raises(ValueError, match="nodes and modes"):
        RetargetSolver(built["levels"])


# ------------------------------------------------------------------ fixed levels only
def test_remaining_source_replaces_fields_once():
    spec = _levels_spec("    limit charges 2", circuit_initial=True)
    text = remaining_source(spec.source, spec.file, "closed", "onoff", 5,
                            {"y": 0.01, "ydot": -3.5}, {"y": "rad", "ydot": "rad/s"}, "on", 1)
    assert text.count("initial") == 1 and "initial on" in text
    block = text[text.index("task closed"):]
    block = block[:block.index("}")]  # the example has more tasks; only this one changes
    assert block.count("steps") == 1 and "steps 5" in block and "limit charges 1" in block
    t = pzc.loads(text).tasks["closed"]
    assert t.steps == 5 and t.charge_limit == 1
    assert {s.signal: s.value for s in t.start} == {"y": 0.01, "ydot": -3.5}


def test_step_model_fixes_the_past_and_shifts_final_rows_only(built):
    compiled = built["levels"]
    rm = receding_model(compiled)
    ir = rm.ir
    m = step_model(rm, [0, 0, 1], np.array([0.01, -2.0]))
    z = rm.lowered.layout.indicators
    assert m.lb[z.index(2, 1)] == m.ub[z.index(2, 1)] == 1.0
    assert m.lb[z.index(2, 0)] == m.ub[z.index(2, 0)] == 0.0
    changed = np.flatnonzero((m.row_lo != ir.row_lo) | (m.row_hi != ir.row_hi))
    assert set(changed) == set(range(rm.final_rows.start, rm.final_rows.stop))
    assert np.allclose((ir.row_lo - m.row_lo)[rm.final_rows] * rm.row_scale, [0.01, -2.0])
    assert (m.A != ir.A).nnz == 0 and np.array_equal(m.c, ir.c)
    assert np.array_equal(ir.lb, compiled.lowered.ir.lb)  # the nominal model is unchanged


def test_levels_unreachable_box_falls_back_to_minimum_final_error(built):
    compiled, offset = built["levels"], -15.0
    r = run_receding(compiled, Disturbance(offset_V=offset))
    assert r.fallbacks and not r.closed.ok
    assert all(s.reason for s in r.solves if s.fallback)
    # at a fallback step with few steps left, no legal continuation predicts a smaller
    # position error than the fallback's (brute force over every on/off continuation)
    task, mech = compiled.switched, mechanics(compiled.switched)
    plant, rows, V = task.actuators[0].plant, task.actuators[0].final, task.mode_values()[:, 0]
    A, B, S = plant.A, plant.B, plant.S
    N = task.steps
    k = max(r.fallbacks[0], N - 10)
    assert k in r.fallbacks
    xs = plant_run(mech, circuit_run(task, r.closed.levels)[1:], Disturbance(offset_V=offset),
                   np.zeros((N, 2)))

    def violation(tail, row=rows[0]):
        x = xs[k].copy()
        for l in tail:
            x = A @ x + B * V[l]
        y = (S @ x)[row.signal]
        return max(row.lo - y, y - row.hi, 0.0)

    solver = RowShiftSolver(compiled)
    past = list(r.closed.levels[:k])
    plan, _ = solver.fallback(past, solver.shift(past, xs[k]))
    tails = list(itertools.product(range(2), repeat=N - k))
    best = min(violation(t) for t in tails)
    assert violation(plan[k:]) == pytest.approx(best, abs=1e-9)
    # and the re-optimisation really had no solution: no continuation meets every box
    assert all(max(violation(t, row) for row in rows) > 0 for t in tails)


# -------------------------------------------------------------- a circuit with a state
def test_retarget_is_the_rebuilt_task_at_a_step_with_a_charge_used(built):
    compiled = built["modes"]
    a = run_receding(compiled, Disturbance(offset_V=-4.0))
    k, task = 12, compiled.switched
    past, c, x = list(a.closed.levels[:k]), a.closed_nodes[k], a.closed.states[k]
    mine = retarget(task, past, c, x)
    text = TextStepSolver(compiled).remaining(past, c, x).switched
    assert (mine.steps, mine.initial_mode, mine.charge_limit) == (text.steps, text.initial_mode,
                                                                  text.charge_limit) == (8, "w1", 0)
    assert np.allclose(mine.c0, text.c0) and np.allclose(mine.loads[0].x0, text.loads[0].x0)


def test_modes_unreachable_box_falls_back_to_minimum_final_error(built, minus10):
    compiled, r = built["modes"], minus10
    assert r.fallbacks == list(range(10, 20)) and not r.closed.ok
    assert all(s.reason and s.status == "fallback" for s in r.solves if s.fallback)
    assert r.open.final["theta"] == pytest.approx(-0.008023, abs=1e-4)
    assert r.closed.final["theta"] == pytest.approx(0.078816, abs=1e-4)
    assert "fallback (minimum final error) at step(s) 10, 11" in render_text(r)
    # at a fallback step with 5 steps left, no legal continuation (graph, charge limit)
    # predicts a smaller position error than the fallback's, and none meets every box
    task, k = compiled.switched, 15
    sub = retarget(task, list(r.closed.levels[:k]), r.closed_nodes[k], r.closed.states[k])
    tail, viol, _ = min_error_tail(sub, r.closed.levels[k:])
    tails = [t for t in itertools.product(range(len(task.modes)), repeat=sub.steps)
             if sub.legal(t) and sub.sequence_cost(t)["charges"] <= sub.charge_limit]
    errors = np.array([violations(sub, t) for t in tails])
    tol = sub.loads[0].final[0].tolerance
    assert viol[0] == pytest.approx(errors[:, 0].min(), abs=2e-4 * tol)
    assert np.all(errors.max(axis=1) > 0)
    assert np.array_equal(tail, r.closed.levels[k:])  # the loop applied that plan


@pytest.mark.slow
def test_two_actuators_share_the_offset_and_the_loop_runs():
    # section 3.3.6's circuit: both actuators' mechanics are measured, the offset
    # reaches both, and the report names the signals per actuator
    c = pzc.build(pzc.load(EXAMPLES / "two_actuators.pzs"), "coordinated")
    r = run_receding(c, Disturbance())
    assert np.array_equal(r.closed.levels, r.open.levels) and r.closed.ok
    assert set(r.boxes) == {"leg1.theta", "leg1.omega", "leg2.theta", "leg2.omega"}


@pytest.mark.slow
def test_benchmark_case2_loop_same_decisions(capsys):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import receding_reuse

    out = receding_reuse.main(["--quick", "--case", "modes"])
    assert out["disagreements"] == 0 and out["modes"]["resolves"] == 20
    assert "receding_recovery.pzs (modes)" in capsys.readouterr().out


# ------------------------------------------------------------------------------- CLI
# `pzc simulate SPEC --offset 2V --json` in a real process: test_cli_smoke.py
def test_cli_text_missed_box_exits_1(tmp_path):
    png = tmp_path / "rh.png"
    code, out, err = run_cli("simulate", LEVELS, "--offset=-15V", "--plot", png)
    assert code == 1, err
    assert "MISSED" in out and "fallback (minimum final error)" in out
    assert png.stat().st_size > 0


def test_cli_bad_arguments_exit_2(capsys, tmp_path):
    assert main(["simulate", str(LEVELS), "--offset", "2"]) == 2
    assert main(["simulate", str(LEVELS), "--noise", "0.001rad,0.1V"]) == 2
    err = capsys.readouterr().err
    assert "<--offset>:1:1" in err and "cannot be converted to rad/s" in err
    assert "Traceback" not in err
    assert main(["simulate", str(LEVELS), "--noise", "0.001rad"]) == 2
    assert main(["simulate", str(LEVELS), "--plot", str(tmp_path / "x.pdfx")]) == 2  # not a plot format
    # circuits with modes re-solve with the exact mode DP: no MILP back end to choose
    assert main(["simulate", str(MODES), "--backend", "pyomo"]) == 2
    assert main(["simulate", str(MODES), "--noise", "0.001rad"]) == 2  # one per signal
    assert "theta [rad], omega [rad/s]" in capsys.readouterr().err


def test_cli_infeasible_nominal_exits_1(tmp_path, capsys):
    bad = tmp_path / "bad.pzs"
    bad.write_text(TEXT.replace("0.1 rad +- 0.01 rad", "2 rad +- 0.01 rad"))
    assert main(["simulate", str(bad)]) == 1
    assert "nothing to compare" in capsys.readouterr().err


def test_simulate_refuses_minimize_error_with_a_position():
    """The receding loop shifts the rows of one box problem: `minimize error` is a
    positioned usage error, no traceback (the objective line of examples/error.pzs)."""
    code, _, err = run_cli("simulate", "examples/error.pzs", "--task", "settle", "--offset", "2V")
    assert code == 2 and "Traceback" not in err
    assert "error[E-unsupported]" in err and "minimize error" in err


def test_cli_modes_json_has_open_and_closed_final_states():
    code, out, err = run_cli("simulate", MODES, "--offset", "2V", "--json")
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


def test_cli_modes_spec_disturbance_noise_and_plot(tmp_path, capsys):
    png = tmp_path / "rh.png"
    code, out, err = run_cli("simulate", MODES, "--task", "minus4", "--plot", png)
    assert code == 0, err
    assert "offset -4 V" in out and "us = 1.18162 V" in out
    assert png.stat().st_size > 0
    code = main(["simulate", str(MODES), "--noise", "0.001rad,1rad/s", "--seed", "3", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == (0 if doc["closed"]["ok"] else 1)
    assert doc["disturbance"]["noise_std"] == [0.001, 1.0] and doc["disturbance"]["seed"] == 3

"""Receding-horizon closed loop (thesis 2.5.3 / 3.3.5, `pzc simulate`)."""
from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import pzc
from conftest import EXAMPLES, run_cli
from pzc.analysis.receding import (Disturbance, RecedingInfeasible, StepSolver, plant_run,
                                   receding_model, run_receding, step_model)
from pzc.analysis.receding_text import TextStepSolver, remaining_source
from pzc.cli import main
from pzc.lower import LoweringOptions

SPEC = EXAMPLES / "receding.pzs"
TEXT = SPEC.read_text()


@pytest.fixture(scope="module")
def compiled():
    return pzc.build(pzc.load(SPEC))


def test_zero_disturbance_closed_loop_is_the_open_loop(compiled):
    r = run_receding(compiled, Disturbance())
    assert np.array_equal(r.closed.levels, r.open.levels)
    assert r.closed.final == r.open.final and r.fallbacks == []
    nominal = pzc.compile(pzc.load(SPEC))  # the open loop is the compiled optimum
    assert r.open.energy_J == pytest.approx(nominal.energy_J, rel=1e-12)
    assert r.open.final["y"] == pytest.approx(nominal.final["y"], abs=1e-6)
    assert r.open.ok and r.closed.ok and len(r.solves) == 22
    # zero noise with a seed is no noise
    z = run_receding(compiled, Disturbance(noise_std=(0.0, 0.0), seed=1))
    assert np.array_equal(z.closed.levels, r.closed.levels)


@pytest.mark.parametrize("offset, open_y, closed_y, fallbacks", [
    (2.0, 0.1196, 0.1003, []),           # independent check: 0.1196 / 0.1003
    (-4.0, 0.0581, 0.0918, [15, 16, 17]),  # independent check: 0.0581 / 0.0853 (see docs)
])
def test_thesis_offsets(compiled, offset, open_y, closed_y, fallbacks):
    r = run_receding(compiled, Disturbance(offset_V=offset))
    assert r.open.final["y"] == pytest.approx(open_y, abs=5e-5)
    assert r.closed.final["y"] == pytest.approx(closed_y, abs=5e-5)
    assert r.fallbacks == fallbacks
    assert not r.open.ok and r.closed.ok
    # the plant trajectory is the disturbed recursion of the applied inputs
    A, B = compiled.discrete.plant.A, compiled.discrete.plant.B
    xs = r.closed.states
    for k in range(r.steps):
        assert np.allclose(xs[k + 1], A @ xs[k] + B * (r.closed.input_V[k] + offset))
    assert r.closed.charges == 1 and r.open.charges == 1


def _spec_with(extra: str, circuit_initial: bool = False):
    text = TEXT.replace("    minimize energy", "    minimize energy\n" + extra)
    if circuit_initial:
        text = text.replace("    on  -> off  drain", "    on  -> off  drain\n    initial off")
    return pzc.loads(text, "receding_variant.pzs")


@pytest.mark.parametrize("extra, initial", [("", False), ("    limit charges 1", True)])
def test_reuse_takes_the_decisions_of_rebuilding_from_text_at_every_step(extra, initial):
    compiled = pzc.build(_spec_with(extra, initial))
    reuse, text = StepSolver(compiled), TextStepSolver(compiled)
    task = compiled.discrete
    S, A = task.plant.S, task.plant.A
    r = run_receding(compiled, Disturbance(offset_V=-4.0), solver=reuse)
    xs = r.closed.states
    past, x_pred = [], task.x0.copy()
    for k in range(r.steps):  # the reused step model vs the rebuilt one, plan by plan
        shift = (S @ np.linalg.matrix_power(A, r.steps - k) @ (xs[k] - x_pred))[[0, 1]]
        a = reuse.solve(past, shift, xs[k])
        b = text.solve(past, shift, xs[k])
        assert np.array_equal(a[0], b[0]), k
        assert a[2] == b[2]  # both fall back, or neither
        past.append(int(r.closed.levels[k]))
        x_pred = A @ x_pred + task.plant.B * task.voltages[past[-1]]
    assert past == list(r.closed.levels)


def test_text_loop_equals_reuse_loop_with_offset(compiled):
    a = run_receding(compiled, Disturbance(offset_V=2.0))
    b = run_receding(compiled, Disturbance(offset_V=2.0), solver=TextStepSolver(compiled))
    assert np.array_equal(a.closed.levels, b.closed.levels)


def test_remaining_source_replaces_fields_once():
    spec = _spec_with("    limit charges 2", circuit_initial=True)
    text = remaining_source(spec.source, spec.file, "closed", "onoff", 5,
                            {"y": 0.01, "ydot": -3.5}, {"y": "rad", "ydot": "rad/s"}, "on", 1)
    assert text.count("initial") == 1 and "initial on" in text
    block = text[text.index("task closed"):]
    block = block[:block.index("}")]  # the example has more tasks; only this one changes
    assert block.count("steps") == 1 and "steps 5" in block and "limit charges 1" in block
    t = pzc.loads(text).tasks["closed"]
    assert t.steps == 5 and t.charge_limit == 1
    assert {s.signal: s.value for s in t.start} == {"y": 0.01, "ydot": -3.5}


def test_step_model_fixes_the_past_and_shifts_final_rows_only(compiled):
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


def test_unreachable_box_falls_back_to_minimum_final_error(compiled):
    offset = -15.0
    r = run_receding(compiled, Disturbance(offset_V=offset))
    assert r.fallbacks and not r.closed.ok
    assert all(s.reason for s in r.solves if s.fallback)
    # at a fallback step with few steps left, no legal continuation predicts a smaller
    # position error than the fallback's (brute force over every on/off continuation)
    task = compiled.discrete
    A, B, S = task.plant.A, task.plant.B, task.plant.S
    N = task.steps
    k = max(r.fallbacks[0], N - 10)
    assert k in r.fallbacks
    xs = plant_run(task, r.closed.levels, Disturbance(offset_V=offset), np.zeros((N, 2)))
    box = task.final[0]

    def violation(tail, row=box):
        x = xs[k].copy()
        for l in tail:
            x = A @ x + B * task.voltages[l]
        y = (S @ x)[row.signal]
        return max(row.lo - y, y - row.hi, 0.0)

    solver = StepSolver(compiled)
    plan, _ = solver.fallback(list(r.closed.levels[:k]), _shift(task, r.closed.levels[:k], xs[k]))
    tails = list(itertools.product(range(2), repeat=N - k))
    best = min(violation(t) for t in tails)
    assert violation(plan[k:]) == pytest.approx(best, abs=1e-9)
    # and the re-optimisation really had no solution: no continuation meets every box
    assert all(max(violation(t, row) for row in task.final) > 0 for t in tails)


def _shift(task, past, x_meas):
    A, B, S = task.plant.A, task.plant.B, task.plant.S
    x = task.x0.copy()
    for l in past:
        x = A @ x + B * task.voltages[l]
    return (S @ np.linalg.matrix_power(A, task.steps - len(past)) @ (x_meas - x))[[r.signal for r in task.final]]


def test_noise_is_seeded(compiled):
    d = Disturbance(noise_std=(1e-3, 1.0), seed=7)
    a, b = run_receding(compiled, d), run_receding(compiled, d)
    assert np.array_equal(a.closed.states, b.closed.states)
    assert np.array_equal(a.open.states, b.open.states)
    c = run_receding(compiled, Disturbance(noise_std=(1e-3, 1.0), seed=8))
    assert not np.array_equal(a.open.states, c.open.states)


def test_refusals():
    with pytest.raises(ValueError, match="condensed"):
        receding_model(pzc.build(pzc.load(SPEC), options=LoweringOptions(dynamics="sparse")))
    with pytest.raises(ValueError, match="fixed levels"):
        receding_model(pzc.build(pzc.load(EXAMPLES / "recovery_dynamic.pzs"), "dynamic"))
    bad = pzc.build(pzc.loads(TEXT.replace("0.1 rad +- 0.01 rad", "2 rad +- 0.01 rad")))
    with pytest.raises(RecedingInfeasible):
        run_receding(bad, Disturbance(offset_V=2.0))


# ------------------------------------------------------------------------------- CLI
# `pzc simulate SPEC --offset 2V --json` in a real process: test_cli_smoke.py
def _cli(*args):
    return run_cli("simulate", SPEC, *args)


def test_cli_text_missed_box_exits_1(tmp_path):
    png = tmp_path / "rh.png"
    code, out, err = _cli("--offset=-15V", "--plot", png)
    assert code == 1, err
    assert "MISSED" in out and "fallback (minimum final error)" in out
    assert png.stat().st_size > 0


def test_cli_bad_arguments_exit_2(capsys, tmp_path):
    assert main(["simulate", str(SPEC), "--offset", "2"]) == 2
    assert main(["simulate", str(SPEC), "--noise", "0.001rad,0.1V"]) == 2
    err = capsys.readouterr().err
    assert "<--offset>:1:1" in err and "cannot be converted to rad/s" in err
    assert "Traceback" not in err
    assert main(["simulate", str(SPEC), "--noise", "0.001rad"]) == 2
    assert main(["simulate", str(SPEC), "--plot", str(tmp_path / "x.pdfx")]) == 2  # not a plot format
    # circuits with modes re-solve with the exact mode DP: no MILP back end to choose
    assert main(["simulate", str(EXAMPLES / "receding_recovery.pzs"), "--backend", "pyomo"]) == 2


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
    assert "error[E-usage]" in err and "minimize error" in err

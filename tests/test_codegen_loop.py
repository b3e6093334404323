"""The law in the loop (`pzc simulate --law DIR`, pzc/codegen/closed_loop.py): the
receding loop with a law deciding, compared step by step with the exact re-solver, ties
named. These tests drive the comparison with laws written in Python (the exact DP with
and without the Python loop's plan keeping, and a law that errs), so what they check
does not depend on the generator; tests/test_codegen_onboard.py runs the generated C."""
from __future__ import annotations

import numpy as np
import pytest

import pzc
from conftest import EXAMPLES, run_cli
from pzc.analysis.receding import Disturbance, RecedingInfeasible
from pzc.analysis.receding.resolve_dp import RetargetSolver
from pzc.codegen import closed_loop as cl

MODES = EXAMPLES / "receding_recovery.pzs"


class DPLaw:
    """An exact law in Python: the exact mode DP on the remaining task from the state the
    loop passes (x(k), then c(k-1), then the charge limit's entries), re-planning at every step (no plan kept), so where
    several remainders are optimal it may pick another one than the Python loop."""

    def __init__(self, compiled, wrong_at: int = -1):
        self.task = compiled.switched
        self.solver = RetargetSolver(compiled)
        self.state_names, self.steps = cl.law_state_names(self.task), self.task.steps
        self.order = sum(ld.plant.order for ld in self.task.actuators)
        self.nodes = slice(self.order, self.order + self.task.n_nodes)
        self.past: list[int] = []
        self.wrong_at = wrong_at

    def decide(self, k: int, x):
        past = self.past[:k]
        try:
            modes, *_ = self.solver.solve(past, x[self.nodes], x[:self.order], None)
        except RecedingInfeasible:
            return cl.PZC_NO_FEASIBLE, []
        tail = [int(m) for m in modes[k:]]
        if k == self.wrong_at:  # a law that errs: another legal first mode
            sub = self.solver.remaining(past, x[self.nodes], x[:self.order])
            tail = next(t for t in ([m] + tail[1:] for m in range(len(self.task.modes)))
                        if t[0] != tail[0] and sub.legal(t))
        self.past = past + [tail[0]]
        return tail[0], tail


@pytest.fixture(scope="module")
def compiled():
    return pzc.build(pzc.load(MODES), "plus2")


@pytest.fixture(scope="module")
def plus2(compiled):
    """The exact Python law's loop at +2 V."""
    return cl.run_with_law(compiled, Disturbance(offset_V=2.0), DPLaw(compiled))


def test_the_law_state_is_plant_then_nodes(compiled):
    """Then the charge limit's entries (the task has `limit charges 1`, pzc.codegen.charges)."""
    assert cl.law_state_names(compiled.switched) == ("leg.theta", "leg.omega", "recovery.u",
                                                     "recovery.us", "charges.left", "charges.closed")


def test_an_exact_law_never_disagrees_beyond_ties(plus2):
    loop = plus2
    assert len(loop.steps) == 20 and loop.same_sequence
    assert loop.disagreements == [] and loop.ok
    assert loop.law.closed.ok and loop.exact.closed.ok
    # every step where the two decide otherwise is a tie of the maximised final us
    assert all(s.tie for s in loop.steps if not s.agrees)
    assert loop.law.closed_nodes[-1][1] == pytest.approx(loop.exact.closed_nodes[-1][1], rel=1e-9)
    text = cl.render_text(loop)
    assert "Python exact closed loop:" in text
    assert f"decided as the exact re-solver at {sum(s.agrees for s in loop.steps)} of 20 steps" in text
    for step in loop.ties:
        assert f"step {step}: law " in text and "an exact tie" in text


def test_a_law_that_errs_is_named_at_its_step(compiled):
    loop = cl.run_with_law(compiled, Disturbance(offset_V=2.0), DPLaw(compiled, wrong_at=3))
    assert 3 in loop.disagreements and not loop.ok
    assert "step 3: law" in cl.render_text(loop) and "NOT a tie" in cl.render_text(loop)
    d = loop.to_dict()
    assert d["ok"] is False and 3 in d["disagreements"] and len(d["steps"]) == 20


def test_a_law_for_another_task_is_a_usage_error(compiled):
    class Other:
        state_names, steps = ("m.theta", "m.omega"), 3

    with pytest.raises(cl.UsageError, match=r"the law reads the state \(m.theta, m.omega\) over 3 "
                       r"steps, task 'plus2' has \(leg.theta, leg.omega, recovery.u, recovery.us, charges.left, "
                       r"charges.closed\)"):
        cl.LawStepSolver(compiled, Other(), None)


def test_tie_rule_on_the_remaining_task(compiled, plus2):
    task = compiled.switched
    seq = plus2.law.open.levels  # the nominal optimum, from the nominal start
    assert cl.is_exact_tie(task, seq, seq)
    assert not cl.is_exact_tie(task, seq[:-1], seq)  # too short
    worse = np.zeros_like(seq)  # all "hold"-type first mode: misses the box
    assert not cl.is_exact_tie(task, worse, seq)


def test_simulate_law_option_without_a_law_directory(tmp_path):
    code, out, err = run_cli("simulate", str(MODES), "--task", "plus2", "--law", str(tmp_path))
    assert code == 2 and out == ""
    assert "pzc_law.h, pzc_law.c not found; expected the output directory of `pzc codegen`" in err
    assert "Traceback" not in err


def test_simulate_law_without_a_host_compiler(tmp_path, monkeypatch):
    import codegen_fixture as fx

    law = fx.write_law(tmp_path / "law")
    monkeypatch.setenv("CC", "no-such-cc")
    code, out, err = run_cli("simulate", str(MODES), "--task", "plus2", "--law", str(law))
    assert code == 2 and out == "" and "Traceback" not in err
    assert "pzc: error: no host C compiler found (tried no-such-cc on PATH)" in err


def test_simulate_law_for_another_task(tmp_path):
    import codegen_fixture as fx

    law = fx.write_law(tmp_path / "law")
    code, out, err = run_cli("simulate", str(MODES), "--task", "plus2", "--law", str(law))
    assert code == 2 and out == ""
    assert ("the law reads the state (m.theta, m.omega) over 3 steps, task 'plus2' has "
            "(leg.theta, leg.omega, recovery.u, recovery.us, charges.left, charges.closed) over 20 steps") in err


def test_simulate_q15_law_needs_its_scales(tmp_path):
    import codegen_fixture as fx

    law = fx.write_law(tmp_path / "law", "q15")
    code, out, err = run_cli("simulate", str(MODES), "--task", "plus2", "--law", str(law))
    assert code == 2 and out == ""
    assert "a q15 law reads x * 32768 / scale, and its certificate.json gives no state_scale" in err

"""Passes as reductions (pzc/lower/chain.py): the chain applies in order, inverts in
reverse, refuses a pass whose prerequisites are missing, and its inverse turns a back
end's solution of the scaled IR into the task's answer."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import pzc.pipeline as api
from conftest import EXAMPLES
from pzc.ir import IRModel, Solution, Status
from pzc.lower.chain import Chain, Lowered, NotAccepted, Reduction
from pzc.lower.layout import Layout
from pzc.lower import LoweringOptions, default_chain, lower
from pzc.lower.passes.final_box import FinalBox
from pzc.lower.passes.mode_indicators import ModeIndicators
from pzc.solvers import SolveOptions, get_backend


class Toy(Reduction):
    """Records its calls; its inverse data is its own tag, and its inverse appends it."""

    def __init__(self, tag: str, calls: list):
        self.name, self.tag, self.calls = f"toy-{tag}", tag, calls

    def apply(self, lowered):
        self.calls.append(("apply", self.tag))
        return lowered.with_(lowered.ir.mark_pass(self.name)), f"data-{self.tag}"

    def invert(self, solution, data):
        self.calls.append(("invert", self.tag, data))
        return replace(solution, message=solution.message + self.tag)


def test_chain_applies_in_order_and_inverts_in_reverse():
    calls: list = []
    chain = Chain([Toy("a", calls), Toy("b", calls)])
    lowered, inverses = chain.apply(Lowered(None, IRModel()))
    assert calls == [("apply", "a"), ("apply", "b")] and inverses == ["data-a", "data-b"]
    assert lowered.passes == ("toy-a", "toy-b")
    calls.clear()
    assert chain.invert(Solution(Status.OPTIMAL), inverses).message == "ba"
    assert calls == [("invert", "b", "data-b"), ("invert", "a", "data-a")]


def test_lowered_invert_undoes_every_chain_it_went_through():
    calls: list = []
    first = Chain([Toy("a", calls)]).lower(Lowered(None, IRModel()))
    both = Chain([Toy("b", calls), Toy("c", calls)]).lower(first)
    calls.clear()
    assert both.invert(Solution(Status.OPTIMAL)).message == "cba"
    assert [c[1] for c in calls] == ["c", "b", "a"]
    assert first.invert(Solution(Status.OPTIMAL)).message == "a"  # its input is unchanged


def test_a_pass_refuses_a_model_without_its_prerequisite():
    task = api.build(api.load(EXAMPLES / "table21.pzs"), "loose").switched
    calls: list = []
    chain = Chain([ModeIndicators(True), FinalBox(True), Toy("after", calls)])
    with pytest.raises(NotAccepted) as err:
        chain.apply(Lowered(task, IRModel()))
    assert err.value.pass_name == "final-box"
    assert "Layout.final_map (set by a dynamics pass)" in str(err.value)
    assert calls == []  # nothing after the refusal ran
    assert not FinalBox(True).accepts(Lowered(task, IRModel()))


def test_indicator_passes_refuse_the_other_kind_of_circuit():
    levels = api.build(api.load(EXAMPLES / "table21.pzs"), "loose").switched
    modes = api.build(api.load(EXAMPLES / "recovery_dynamic.pzs"), "dynamic").switched
    with pytest.raises(NotAccepted, match="set up for a circuit with a continuous state"):
        Chain([ModeIndicators(False)]).apply(Lowered(levels, IRModel(), Layout(bounds=object())))
    with pytest.raises(NotAccepted, match="set up for a finite-state task"):
        Chain([ModeIndicators(True)]).apply(Lowered(modes, IRModel()))
    with pytest.raises(NotAccepted, match=r"Layout.bounds \(set by pzc.lower.driver.start\)"):
        Chain([ModeIndicators(False)]).apply(Lowered(modes, IRModel()))


def test_layout_facts_are_typed():
    with pytest.raises(TypeError):
        Lowered(None, IRModel()).with_(states=None)  # the old one-letter key is no fact


def test_invert_of_table21_gives_the_sequence_and_energy_in_joules():
    """HiGHS on the scaled IR of table21 `loose`; the inverse gives what the hand-written
    unscaling and decoding gave before (numbers from the commit before the chain)."""
    compiled = api.build(api.load(EXAMPLES / "table21.pzs"), "loose")
    lowered = compiled.lowered
    raw = get_backend("highs").solve(lowered.ir, compiled.switched, SolveOptions())
    sol = lowered.invert(raw)
    assert sol.levels.tolist() == [0] * 8 + [1] * 4 + [0] * 8
    assert sol.objective == pytest.approx(4.000533333333333e-07, rel=1e-9)
    assert sol.bound == pytest.approx(4.000533333333333e-07, rel=1e-9)
    scaling, z = lowered.ir.scaling, lowered.layout.indicators
    assert raw.objective == pytest.approx(sol.objective / scaling.obj_scale, rel=1e-12)
    np.testing.assert_array_equal(sol.x, raw.x * scaling.col_scale)
    assert np.array_equal(sol.levels, np.argmax(sol.x[z.slice].reshape(z.shape), axis=1))
    assert raw.levels is None and raw.x is not None  # the back end's own solution is untouched


def test_invert_of_recovery_dynamic_gives_modes_state_and_volts():
    """The mode chain's inverse on the scaled IR of recovery_dynamic `dynamic`, fed the
    optimum HiGHS found there (16.238601505537257 V, the sequence below, before the
    chain): the mode sequence, the circuit state and the objective come back."""
    compiled = api.build(api.load(EXAMPLES / "recovery_dynamic.pzs"), "dynamic")
    task, lowered = compiled.switched, compiled.lowered
    seq = np.array([1, 1, 1, 1, 1, 1, 5, 2, 2, 4, 4, 4, 4, 4, 4, 2, 4, 4, 4, 6])
    state = task.run(seq)
    assert state[-1] == pytest.approx([0.0, 16.238601505537257], abs=1e-9)
    w, c, scaling = lowered.layout.indicators, lowered.layout.circuit_state, lowered.ir.scaling
    x = np.zeros(lowered.ir.n_vars)
    x[w.slice] = np.eye(w.shape[1])[seq].ravel()
    x[c.slice] = state.ravel()
    raw = Solution(Status.OPTIMAL, x=x / scaling.col_scale,
                   objective=16.238601505537257 / scaling.obj_scale, solver="test")
    sol = lowered.invert(raw)
    assert sol.levels.tolist() == seq.tolist()
    np.testing.assert_allclose(sol.state, state, rtol=0, atol=0)
    assert sol.objective == pytest.approx(16.238601505537257, rel=1e-12)
    assert np.all(scaling.col_scale[c.slice] == 1.0)  # the voltages stay in volts


def test_scaling_scales_plant_states_and_never_circuit_voltages():
    task = api.build(api.load(EXAMPLES / "table21.pzs"), "loose").switched
    sparse = lower(task, LoweringOptions(dynamics="sparse"))
    x = sparse.layout.plant_states
    assert np.any(sparse.ir.scaling.col_scale[x.slice] != 1.0)
    assert sparse.layout.circuit_state is None


def test_the_ir_declares_its_decision_columns_and_sum_of_squares():
    levels = api.build(api.load(EXAMPLES / "table21.pzs"), "loose").lowered
    modes = api.build(api.load(EXAMPLES / "recovery_dynamic.pzs"), "dynamic").lowered
    error = api.build(api.load(EXAMPLES / "error.pzs"), "settle").lowered
    for lowered in (levels, modes, error):
        assert lowered.ir.structure.one_hot == lowered.layout.indicators
    assert error.ir.structure.sum_of_squares
    assert not levels.ir.structure.sum_of_squares and not modes.ir.structure.sum_of_squares


def test_scaling_inverse_units():
    """IR solutions come back in physical units, even without an incumbent (a dual bound
    at a time limit); a structured solver's answer (levels, no x) is physical already."""
    lowered = api.build(api.load(EXAMPLES / "table21.pzs"), "loose").lowered
    s = lowered.ir.scaling.obj_scale
    stopped = lowered.invert(Solution(Status.TIME_LIMIT, bound=2.0))
    assert stopped.bound == pytest.approx(2.0 * s) and stopped.levels is None
    structured = Solution(Status.OPTIMAL, objective=3e-7, bound=3e-7, levels=np.zeros(20, int))
    assert lowered.invert(structured).objective == 3e-7


def test_every_pass_states_accepts_produces_and_inverse():
    """The docstring is the pass's spec (MOI style): what it takes, makes and undoes."""
    import inspect

    levels = api.build(api.load(EXAMPLES / "table21.pzs"), "loose").switched
    error = api.build(api.load(EXAMPLES / "error.pzs"), "settle").switched
    modes = api.build(api.load(EXAMPLES / "recovery_dynamic.pzs"), "dynamic").switched
    passes = [p for task in (levels, error)
              for o in (LoweringOptions(), LoweringOptions(transitions="edgeflow", dynamics="sparse"))
              for p in default_chain(task, o)]
    passes += [p for t in ("pairwise", "edgeflow") for pr in ("hull", "bigm", "naive")
               for p in default_chain(modes, LoweringOptions(t, products=pr))]
    for p in passes:
        text = (inspect.getmodule(type(p)).__doc__ or "") + (type(p).__doc__ or "")
        for word in ("Accepts:", "Produces:", "Inverse:"):
            assert word in text, f"{p.name}: no {word!r} in its docstring"

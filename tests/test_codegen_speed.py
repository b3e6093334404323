"""The faster measurement of `pzc codegen` (issue 14, generation time) gives the figures
the straightforward one gives: the emulator's block counter in C counts each decision
as the Python block hook with :func:`pzc.codegen.emulate.thumb_instructions` does, and
the exactness check's shared re-simulation (:class:`pzc.codegen.exactness.Replay`)
gives, bit for bit, the final signals, legality and cost of re-simulating the plan on
each point's own remaining-horizon task."""
from __future__ import annotations

import numpy as np
import pytest

import codegen_fixture as fx
from pzc import pipeline
from pzc.codegen import emulate, toolchain
from pzc.codegen.exactness import Replay, actuator_states
from pzc.codegen.family import at_state, state_box
from test_codegen import SPEC, SPEC2

MISSING = toolchain.cross_missing_reason() or emulate.missing_reason()
needs_emulator = pytest.mark.skipif(MISSING is not None, reason=MISSING or "")


@needs_emulator
@pytest.mark.parametrize("fmt", ("double", "float32", "q15"))
@pytest.mark.parametrize("target", tuple(toolchain.TARGETS))
def test_native_block_counter_counts_as_the_python_hook(tmp_path, fmt, target):
    from unicorn import UC_HOOK_BLOCK

    law = fx.write_law(tmp_path / "law", fmt)
    host = toolchain.HostLaw(law)
    emu = emulate.EmulatedLaw(toolchain.cross_compile(law, target, tmp_path), host.header, host.scale)
    seen = [0]

    def on_block(uc, address, size, _user):
        seen[0] += emulate.thumb_instructions(bytes(uc.mem_read(address, size)))

    emu.uc.hook_add(UC_HOOK_BLOCK, on_block, begin=toolchain.FLASH_BASE,
                    end=toolchain.FLASH_BASE + toolchain.FLASH_SIZE - 1)
    rng = np.random.default_rng(11)
    counts = []
    for k, x in zip(rng.integers(0, fx.STEPS, 40), rng.uniform(-0.99, 0.99, (40, fx.NX)) * fx.SCALE):
        seen[0] = 0
        counts.append((emu.decide(int(k), x).instructions, seen[0]))
    host.close()
    assert all(c == p for c, p in counts) and min(c for c, _ in counts) > 50


@needs_emulator
def test_the_loop_in_c_runs_each_point_as_a_call_of_its_own(tmp_path):
    """emulator.c's loop over points (EmulatedLaw.run, chunks in emulate.measure) gives
    each point the decision, count and stack depth of a one-point call, and the budget
    stops before the first point at which the instructions so far reach it."""
    law = fx.write_law(tmp_path / "law", "q15")
    host = toolchain.HostLaw(law)
    emu = emulate.EmulatedLaw(toolchain.cross_compile(law, "cortex-m4", tmp_path), host.header, host.scale)
    rng = np.random.default_rng(12)
    steps, states = rng.integers(0, fx.STEPS, 450), rng.uniform(-0.99, 0.99, (450, fx.NX)) * fx.SCALE
    one = [emu.decide(int(k), x) for k, x in zip(steps, states)]
    runs = emu.run(steps, states)
    assert [d.action for d in one] == runs.action.tolist()
    assert [d.instructions for d in one] == runs.count.tolist() and runs.total == sum(runs.count)
    assert [d.stack_bytes for d in one] == runs.stack.tolist()
    assert all(list(d.plan) == runs.plans[i, :fx.STEPS - k].tolist() for i, (d, k) in enumerate(zip(one, steps)))
    budget = sum(d.instructions for d in one[:300]) - 1  # reached inside point 299
    m = emulate.measure(emu, steps, states, runs.action, max_instructions=budget)
    assert m.points == 300 and m.instructions_worst == max(d.instructions for d in one[:300])
    host.close()


@needs_emulator
def test_budget_stops_a_long_decision(tmp_path, monkeypatch):
    """A decision past MAX_INSTRUCTIONS is stopped by the counter and reported."""
    law = fx.write_law(tmp_path / "law", "double")
    host = toolchain.HostLaw(law)
    monkeypatch.setattr(emulate, "MAX_INSTRUCTIONS", 100)
    emu = emulate.EmulatedLaw(toolchain.cross_compile(law, "cortex-m0plus", tmp_path), host.header,
                              host.scale)
    with pytest.raises(RuntimeError, match="did not return within 100 instructions"):
        emu.decide(0, [0.1, 0.2])
    host.close()


@pytest.mark.parametrize("spec_text, task_name", [(SPEC, "small"), (SPEC2.replace("ENERGY", "drawn"), "small")],
                         ids=["levels", "case2"])
def test_replay_equals_re_simulating_each_point(tmp_path, spec_text, task_name):
    path = tmp_path / "t.pzs"
    path.write_text(spec_text)
    spec = pipeline.load(path)
    t = spec.tasks[task_name]
    task = pipeline.switched_task(spec, t)
    box = state_box(t, task)
    rng = np.random.default_rng(3)
    prev = task.mode_index(task.initial_mode)
    for k in (0, 2, task.steps - 1):
        plan = rng.integers(0, len(task.modes), task.steps - k)
        xs = box.sample(6, rng)
        c = xs[0].copy()
        replay = Replay.of(at_state(task, box, xs[0], k, prev), plan)
        for x in xs:
            if not box.levels:  # the shared part is per circuit state: same nodes, other plant
                x = np.concatenate([x[:box.plant], c[box.plant:]])
            sub = at_state(task, box, x, k, prev)
            expected = sub.final_signals(plan, sub.actuators)
            assert np.array_equal(replay.final_signals(actuator_states(task, x)), expected)
            assert replay.legal == sub.legal(plan) and replay.cost == sub.objective_value(plan)


def test_every_stage_of_a_generation_reports_from_its_start_to_its_end(tmp_path):
    """The progress of `pzc codegen` (one bar per stage): the law's bar from before its
    first step, the check's from before its reference, each stage ending at its total."""
    from pzc.codegen import generate

    path = tmp_path / "small.pzs"
    path.write_text(SPEC)
    seen = []
    generate(path, "small", tmp_path / "law", points=300,
             progress=lambda stage, done, total: seen.append((stage, done, total)))
    assert seen[0] == ("law", 0, 12)
    stages = list(dict.fromkeys(stage for stage, _, _ in seen))
    assert stages == (["law", "check", "measure"] if MISSING is None else ["law", "check"])
    for stage in stages:
        first = next(e for e in seen if e[0] == stage)
        last = [e for e in seen if e[0] == stage][-1]
        assert first[1] == 0 and last[1] == last[2] > 0


def test_stage_bars_draw_on_a_terminal_and_nothing_when_piped(monkeypatch):
    import io
    import sys

    from test_progress import terminal

    from pzc.util.progress import activity, stage_bars

    with terminal() as shown:
        with stage_bars() as on_step:
            with activity("schedule t") as say:  # before the first step: its own line
                say("Monte Carlo")
                on_step("law", 0, 3)  # not drawn while the activity's line is live
            for i in range(4):
                on_step("law", i, 3)
            on_step("check", 5, 5)
            with activity("solving") as say:  # inside the bars: silent
                say("nothing to see")
        text = shown()
    assert "schedule t: Monte Carlo" in text and "3/3" in text and "5/5" in text
    assert "check" in text and "nothing to see" not in text
    piped = io.StringIO()
    monkeypatch.setattr(sys, "stderr", piped)
    with stage_bars() as on_step:
        assert on_step is None
    assert piped.getvalue() == ""


@needs_emulator
def test_a_binding_without_its_library_handle_is_a_reason(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "unicorn.unicorn_py3.unicorn", None)  # as a binding without it
    assert "has no unicorn_py3.unicorn.uclib" in emulate.missing_reason()


def test_a_tie_near_zero_energy_is_judged_against_one_charging():
    """The exactness tally's tie rule: relative to the optimum, but never finer than the
    objective's unit (one charging of every node, C Vs^2), so an optimum that is float
    noise around 0 J ties with a plan costing exactly 0, and a real picojoule does not."""
    from conftest import EXAMPLES
    from pzc.codegen.exactness import Tally, objective_unit

    spec = pipeline.load(EXAMPLES / "onboard_recovery.pzs")
    task = pipeline.switched_task(spec, spec.tasks["reach"])
    tally = Tally(task)
    unit = float(np.sum(task.capacitances)) * task.supply ** 2
    assert objective_unit(task) == tally.unit == unit > 0
    assert tally.ties(0.0, -5e-23) and tally.ties(400e-9 * (1 + 1e-10), 400e-9)
    assert not tally.ties(1e-12, 0.0) and not tally.ties(401e-9, 400e-9)

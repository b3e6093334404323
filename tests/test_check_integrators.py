"""The independent check's two ways to a continuous model's final state (pzc/check.py):
the exact solution per held voltage (the default) and numerical integration with
scipy.integrate.solve_ivp (``integrator="ode"``). Both must give the same final signals
and the same verdicts on every example task, for random legal mode sequences (all
examples: ``-m slow``; the default run takes the first example files)."""
from __future__ import annotations

import numpy as np
import pytest

import pzc
import pzc.pipeline as api
from conftest import EXAMPLES
from pzc.check import EXACT, INTEGRATED, check, exact_held_run, integrate, recursion
from pzc.diagnostics import PzcError

#: the final signals of the two methods agree to this (relative to the signal's scale)
AGREE = 1e-8


def random_walk(task, rng) -> list[int]:
    """A legal mode sequence: random successors whose guards hold (empty when none)."""
    succ, prev, c, seq = task.successors(), task.mode_index(task.initial_mode), task.c0.astype(float), []
    for _ in range(task.steps):
        allowed = [m for m in succ[prev] if task.modes[m].allows(c)]
        if not allowed:
            return []
        m = int(rng.choice(allowed))
        c, prev = task.modes[m].apply(c), m
        seq.append(m)
    return seq


def example_tasks(files):
    """(label, switched task) for every task of the files that builds to a switched task
    with a continuous model."""
    for path in files:
        spec = pzc.load(path)
        for name in spec.tasks:
            try:
                task = api.switched_task(spec, spec.tasks[name])
            except PzcError:  # a task only a study runs (e.g. one that needs --sweep)
                continue
            if any(load.plant.Ac is not None for load in task.loads):
                yield f"{path.name}:{name}", task


def assert_methods_agree(label: str, task, seeds=range(3)):
    for seed in seeds:
        seq = random_walk(task, np.random.default_rng(seed))
        if not seq:
            continue
        exact, ode = check(task, seq), check(task, seq, integrator="ode")
        assert exact.method.startswith(EXACT) and ode.method.startswith(INTEGRATED), label
        scale = max(1.0, *(abs(v) for v in ode.final.values()))
        for signal, value in ode.final.items():
            assert exact.final[signal] == pytest.approx(value, rel=AGREE, abs=AGREE * scale), \
                (label, seed, signal)
        assert (exact.inside, exact.scenario_inside, exact.ok) == (ode.inside, ode.scenario_inside, ode.ok), \
            (label, seed)
        assert abs(exact.max_deviation - ode.max_deviation) <= AGREE * scale, (label, seed)


ALL = sorted(EXAMPLES.glob("*.pzs"))


def test_exact_and_ode_agree_on_the_first_examples():
    cases = list(example_tasks(ALL[:4]))
    assert len(cases) >= 4
    for label, task in cases:
        assert_methods_agree(label, task, seeds=range(1))


@pytest.mark.slow
def test_exact_and_ode_agree_on_every_example_task():
    cases = list(example_tasks(ALL))
    assert len(cases) >= 40
    for label, task in cases:
        assert_methods_agree(label, task)


def test_exact_run_is_the_closed_form_of_a_first_order_lag():
    """dx/dt = -x/τ + u/τ from x0: x(T) = u + (x0 - u) e^(-T/τ), a stiff one included."""
    for tau, T in ((1e-3, 2e-3), (5e-11, 1e-3)):
        Ac, Bc = np.array([[-1 / tau]]), np.array([1 / tau])
        got = exact_held_run(Ac, Bc, np.array([3.0]), 20.0, T)
        assert got == pytest.approx([20.0 + (3.0 - 20.0) * np.exp(-T / tau)], rel=1e-13)


def test_exact_solution_equals_the_sampled_recursion_on_a_resonant_plant():
    """Second order, lightly damped: the exact runs end where the ZOH recursion (eq 2.3)
    ends, for a switching input with runs of different lengths."""
    spec = pzc.load(EXAMPLES / "brief.pzs")
    plant = api.switched_task(spec, spec.tasks["step"]).loads[0].plant
    u = np.array([20.0] * 3 + [0.0] * 7 + [20.0] * 1 + [5.0] * 4)
    x0 = np.zeros(plant.Ac.shape[0])
    expected = recursion(plant, x0, u)[-1]
    assert integrate(plant, x0, u) == pytest.approx(expected, rel=1e-9, abs=1e-12 * np.abs(expected).max())


def test_an_unknown_integrator_is_refused():
    spec = pzc.load(EXAMPLES / "brief.pzs")
    plant = api.switched_task(spec, spec.tasks["step"]).loads[0].plant
    with pytest.raises(ValueError, match="unknown integrator 'rk4'"):
        integrate(plant, np.zeros(plant.Ac.shape[0]), np.zeros(3), integrator="rk4")

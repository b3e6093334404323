"""``minimize error`` end to end: the error-objective pass (Q, c, c0 from the final map),
target-only final lines that are no constraints, the scaling of a quadratic objective,
the exact ``enumerate`` join against a naive brute force, the report's re-simulated
error, HiGHS by outer approximation, the refusal of mode circuits and the shipped
example examples/error.pzs.

The brute force here is independent of pzc's solvers: ``itertools.product`` over every
level sequence, legality and charges from the graph (tests/brute.py), the final state by
stepping x <- A x + B u, and the error by its own formula from the weights.
"""
from __future__ import annotations

import itertools
import json
from dataclasses import replace

import numpy as np
import pytest

import pzc
from brute import (actuator, error_task, final_error, final_rows, random_legal_sequence,
                   sequence_cost, simulate, voltages)
from conftest import EXAMPLES, run_cli
from pzc.solvers import BackendRefused, SolveOptions, get_backend
from pzc.solvers.enumerate import EnumerateBackend
from pzc.lower import LoweringOptions, lower
from pzc.diagnostics import PzcError
from pzc.ir import Status

EXAMPLE = EXAMPLES / "error.pzs"

LEG = """
actuator leg {
    inertia 1.4e-12 kg*m^2
    damping 3.4e-11 N*m*s/rad
    stiffness 3.2e-6 N*m/rad
    gain 8e-8 N*m/V
    capacitance 1 nF
    leakage 3 GOhm
}
circuit onoff { supply 20 V level off 0 V level on 20 V off -> on charge on -> off drain }
"""


def spec_of(task_body: str):
    return pzc.loads(LEG + "task e { actuator leg circuit onoff sample 0.1 ms " + task_body + " }")


# ------------------------------------------------------------------ brute force

def brute_error(task):
    """(least error, sequence) over all legal sequences within the charge limit whose
    boxed finals hold (1e-9 relative, as tests/brute.py); (None, None) if none."""
    best, best_seq = None, None
    for seq in itertools.product(range(len(task.modes)), repeat=task.steps):
        prev, legal = task.initial_mode, True
        for i in seq:
            legal = legal and task.mode_names[i] in task.graph[prev]
            prev = task.mode_names[i]
        if not legal:
            continue
        if task.charge_limit is not None and sequence_cost(task, seq)[1] > task.charge_limit:
            continue
        s = simulate(task, seq)
        inside = all(r.lo - 1e-9 * max(abs(r.lo), abs(r.hi)) <= s[r.signal]
                     <= r.hi + 1e-9 * max(abs(r.lo), abs(r.hi)) for r in final_rows(task)
                     if np.isfinite(r.tolerance))
        if not inside:
            continue
        err = sum(r.weight * (s[r.signal] - r.target) ** 2 for r in final_rows(task))
        if best is None or err < best:
            best, best_seq = err, seq
    return best, best_seq


def random_error_task(seed: int, three: bool = False):
    """A seeded small error task (tests/brute.py ``error_task``) of 5..11 steps (5..8
    with three levels)."""
    rng = np.random.default_rng(seed)
    return error_task(rng, int(rng.integers(5, 9 if three else 12)), three)


def same(a: float, b: float, rel: float = 1e-9) -> bool:
    return abs(a - b) <= rel * max(abs(a), abs(b)) + 1e-15


# ------------------------------------------------------------------ compiler

def test_weights_and_target_only_lines_reach_the_level_task():
    spec = spec_of("horizon 1 ms final theta 0.3 rad final omega 0 rad/s +- 50 rad/s "
                   "weight theta 5.3e4 s^-2 minimize error")
    c = pzc.pipeline.build(spec)
    theta, omega = c.switched.actuators[0].final
    assert theta.weight == pytest.approx(5.3e4) and omega.weight == 1.0
    assert not theta.is_box and (theta.lo, theta.hi) == (-np.inf, np.inf)
    assert omega.is_box
    block = c.lowered.ir.row_block("final")
    assert block.size == 1  # only omega's box is a row: a target only is no constraint
    assert "error-objective" in c.lowered.passes
    assert c.lowered.ir.structure.sum_of_squares  # declared to solvers, not by the pass name


@pytest.mark.parametrize("dynamics", ["condensed", "sparse"])
def test_quadratic_objective_equals_the_weighted_error_of_every_sequence(dynamics):
    task = random_error_task(3)
    lowered = lower(task, LoweringOptions(dynamics=dynamics, scale=True))
    ir, raw = lowered.ir, lowered.layout.unscaled
    rng = np.random.default_rng(0)
    for _ in range(5):
        seq = np.array(random_legal_sequence(task, rng))
        x = np.zeros(raw.n_vars)
        z = lowered.layout.indicators
        x[z.slice] = np.eye(len(task.modes))[seq].ravel()
        if dynamics == "sparse":  # the state columns follow the recursion
            xs = lowered.layout.plant_states
            from pzc.check import recursion

            leg = actuator(task)
            x[xs.slice] = recursion(leg.plant, leg.x0, voltages(task)[seq])[1:].ravel()
        err = final_error(task, simulate(task, seq))
        assert same(raw.objective_value(x), err, 1e-9)
        # the scaled model gives the same value once unscaled (x = col_scale * x_scaled)
        scaled = ir.objective_value(x / ir.scaling.col_scale) * ir.scaling.obj_scale
        assert same(scaled, err, 1e-9)


def test_scaling_normalises_the_quadratic_objective():
    task = random_error_task(5)
    ir = lower(task).ir
    top = max(np.abs(ir.c).max(), np.abs(ir.Q.data).max())
    assert top == pytest.approx(1.0)


def test_step_cost_of_the_error_objective_is_zero():
    # no per-step part: a sequence's objective is the weighted error of its final state
    task = random_error_task(1)
    rng = np.random.default_rng(1)
    for _ in range(5):
        seq = random_legal_sequence(task, rng)
        assert same(task.objective_value(seq), final_error(task, simulate(task, seq)))


# ------------------------------------------------------------------ enumerate

@pytest.mark.parametrize("three", [False, True], ids=["two-level", "three-level"])
def test_enumerate_equals_brute_force(three):
    for seed in range(8):
        task = random_error_task(seed, three)
        best, _ = brute_error(task)
        sol = EnumerateBackend().solve(None, task, SolveOptions())
        if best is None:
            assert sol.status == Status.INFEASIBLE
            continue
        assert sol.status == Status.OPTIMAL, (seed, sol.message)
        assert same(sol.objective, best), (seed, sol.objective, best)
        assert same(final_error(task, simulate(task, sol.levels)), best)


def test_enumerate_refuses_above_its_pair_budget_naming_osqp():
    task = replace(random_error_task(0), steps=16, charge_limit=None)
    with pytest.raises(BackendRefused, match="--backend osqp"):
        EnumerateBackend(max_pairs=1000).solve(None, task, SolveOptions())


def test_a_target_only_line_never_makes_a_task_infeasible():
    # theta 5 rad is far beyond reach: as a target it only costs, it constrains nothing
    spec = spec_of("horizon 1 ms final theta 5 rad final omega 0 rad/s minimize error")
    result = pzc.compile(spec, backend="enumerate")
    assert result.status == "optimal" and result.checked
    assert result.targets == {}  # no box to report


# ------------------------------------------------------------------ report and check

@pytest.mark.parametrize("backend", ["enumerate", "osqp"])
def test_report_objective_is_the_re_simulated_error(backend):
    pytest.importorskip("osqp")
    spec = pzc.load(EXAMPLE)
    result = pzc.compile(spec, task="settle_box", backend=backend)
    assert result.status == "optimal" and result.checked
    terms = result.error_terms
    assert set(terms) == {"theta", "omega"}
    recomputed = sum(t["weight"] * (result.final[s] - t["target"]) ** 2 for s, t in terms.items())
    assert result.objective == pytest.approx(recomputed, rel=1e-12)  # from the ODE check
    assert result.objective == pytest.approx(result.solver_objective, rel=1e-7)  # vs linear map
    assert result.energy_J == pytest.approx(400.067e-9, rel=1e-4)  # energy still reported
    assert result.charges == 1
    assert "minimize error" in pzc.report.render_text(result)


def test_highs_solves_by_outer_approximation():
    # HiGHS has no MIQP: the highs back end runs outer approximation (tests/test_error_oa.py)
    result = pzc.compile(pzc.load(EXAMPLE), task="settle", backend="highs")
    assert result.status == "optimal" and result.checked and result.solver == "highs-oa"
    assert result.objective == pytest.approx(609.35203, rel=1e-7)
    assert result.solver_info["rounds"] >= 1


@pytest.mark.parametrize("backend", ["pyomo", "cvxpy"])
def test_modelling_layers_with_highs_use_the_outer_approximation(backend):
    be = get_backend(backend)
    if not be.available():
        pytest.skip(f"{backend} not installed")
    c = pzc.pipeline.build(pzc.load(EXAMPLE), "settle")
    sol = be.solve(c.lowered.ir, c.switched, SolveOptions())
    assert sol.status == Status.OPTIMAL and sol.solver == "highs-oa"
    assert "outer approximation" in sol.info["route"]


def test_mode_circuit_refuses_with_a_positioned_error():
    text = (EXAMPLES / "recovery_dynamic.pzs").read_text()
    text = text.replace("maximize final us", "minimize error", 1)
    with pytest.raises(PzcError) as err:
        pzc.compile(pzc.loads(text, "modes.pzs"), task="dynamic", backend="enumerate")
    diag = err.value.diagnostics[0]
    assert "minimize error" in diag.message and "not supported" in diag.message
    assert diag.span.line == text.splitlines().index("    minimize error") + 1


# ------------------------------------------------------------------ the example

# examples/README.md: settle (theta target 0.3 rad, omega target 0, weight k/J, one
# charging): one 0.4 ms pulse from 0.8 ms, error 609.352 (rad/s)², theta(N) = 0.293685
SETTLE = dict(error=609.35203, on=list(range(8, 12)), theta=0.293685, omega=22.7640)
SETTLE_BOX = dict(error=9634.2228, on=list(range(7, 12)), theta=0.364319, omega=-13.3567)


@pytest.mark.parametrize("name,expect", [("settle", SETTLE), ("settle_box", SETTLE_BOX)])
def test_example_numbers(name, expect):
    result = pzc.compile(pzc.load(EXAMPLE), task=name, backend="enumerate")
    assert result.status == "optimal" and result.checked
    assert result.objective == pytest.approx(expect["error"], rel=1e-7)
    assert [k for k, s in enumerate(result.sequence) if s == "on"] == expect["on"]
    assert result.final["theta"] == pytest.approx(expect["theta"], abs=1e-6)
    assert result.final["omega"] == pytest.approx(expect["omega"], abs=1e-3)


def test_example_recovery_case1_levels():
    # examples/README.md: 3 steps on, 7 at 9.6 V, 6 at 12.4 V after 4 off; one charging
    result = pzc.compile(pzc.load(EXAMPLE), task="recovery", backend="enumerate")
    assert result.status == "optimal" and result.checked and result.charges == 1
    assert result.objective == pytest.approx(0.1034771, rel=1e-6)
    assert result.sequence == ["off"] * 4 + ["on"] * 3 + ["i1"] * 7 + ["i2"] * 6
    assert result.final["y"] == pytest.approx(0.129945, abs=1e-6)


def test_cli_osqp_json_on_the_example():
    pytest.importorskip("osqp")
    code, out, err = run_cli("compile", "--backend", "osqp", EXAMPLE, "--task", "settle", "--json")
    assert code == 0, err
    doc = json.loads(out)  # stdout is the JSON document alone
    assert doc["status"] == "optimal" and doc["checked"]
    assert doc["objective"] == pytest.approx(SETTLE["error"], rel=1e-7)
    assert doc["solver"] == "bnb" and doc["solver_info"]["gap"] == 0.0
    assert doc["charges"] == 1 and doc["energy_J"] > 0

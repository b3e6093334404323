"""The osqp back end's relaxed penalty method (thesis 2.3.1, pzc/solvers/penalty.py), one
set of properties on every kind of switched task: random on-off tasks (the on-off
relaxation), random three-level tasks (edge flows), random mode circuits with N = 4
(the mode IR), each checked against its naive brute force (tests/brute.py,
tests/mode_tasks.py), and the examples table21 loose, recovery_micro recovery and
recovery_dynamic least_energy through the CLI.

What is pinned: every answer is legal, within the charge limit, inside every final box
and passes the pipeline's independent check whenever the status is FEASIBLE; never
better than brute force, never OPTIMAL, never INFEASIBLE; the measured numbers of
optima each method reaches on each family (OSQP 1.x, defaults of OsqpBackend; see
docs/osqp.md), and the examples' energies, chargings and optimality gaps (the gap is
computed above the back end, :func:`pzc.certify.reference_gap`).
"""
from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Callable, Optional

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("osqp")

import brute  # noqa: E402
import mode_tasks  # noqa: E402
from conftest import EXAMPLES, run_cli  # noqa: E402
from pzc.check import check, sequence_cost  # noqa: E402
from pzc.certify import reference_gap  # noqa: E402
from pzc.ir import Status  # noqa: E402
from pzc.lower import lower  # noqa: E402
from pzc.solvers import BackendRefused, SolveOptions, get_backend  # noqa: E402
from pzc.solvers.osqp import NO_ROUNDING, OsqpBackend  # noqa: E402
from pzc.task.switched import SwitchedTask  # noqa: E402

METHODS = ("improved", "faithful")


def random_onoff_task(seed: int) -> SwitchedTask:
    rng = np.random.default_rng(seed)
    steps = int(rng.integers(6, 12))
    objective = "switches" if seed % 4 == 3 else "energy"
    limit = 1 if seed % 6 == 5 else None
    probe = brute.make_task(steps, [(0, 0.0, 1.0), (1, 0.0, 1.0)], graph=brute.onoff_graph())
    s = brute.simulate(probe, brute.random_legal_sequence(probe, rng))
    tol = np.abs(s) * rng.uniform(0.03, 0.3, size=2) + np.array([1e-3, 1.0])
    target = s + rng.uniform(-0.5, 0.5, size=2) * tol
    return brute.make_task(steps, [(0, target[0], tol[0]), (1, target[1], tol[1])],
                           objective=objective, charge_limit=limit)


def random_three_level_task(seed: int) -> SwitchedTask:
    rng = np.random.default_rng(1000 + seed)
    steps = int(rng.integers(5, 9))
    objective = "switches" if seed % 4 == 3 else "energy"
    limit = 1 if seed % 6 == 5 else None
    probe = brute.make_task(steps, [(0, 0.0, 1.0), (1, 0.0, 1.0)], graph=brute.three_level_graph())
    s = brute.simulate(probe, brute.random_legal_sequence(probe, rng))
    tol = np.abs(s) * rng.uniform(0.03, 0.3, size=2) + np.array([1e-3, 1.0])
    target = s + rng.uniform(-0.5, 0.5, size=2) * tol
    return brute.make_task(steps, [(0, target[0], tol[0]), (1, target[1], tol[1])],
                           graph=brute.three_level_graph(), objective=objective, charge_limit=limit)


def random_circuit_task(seed: int, steps: int = 4):
    """random_mode_task with eq 3.12 replaced by the drawn energy (the only energy the
    MILP, hence the relaxation, expresses)."""
    task = mode_tasks.random_mode_task(seed, steps)
    return replace(task, energy_convention="drawn") if task.objective == "energy" else task


def one_pulse(task, seq) -> bool:
    """The brute-force optimum charges at most once."""
    return sequence_cost(task, np.array(seq)).charges <= 1


def same(a: float, b: float) -> bool:
    """Equal objectives of a finite-state task (both recounted on the same edge costs)."""
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b)) + 1e-15


def dp_same(value: float, best: float) -> bool:
    """Equal objectives of a circuit task (recounted on the circuit maps)."""
    return abs(value - best) <= 1e-7 * max(abs(best), 1e-12) + 1e-12


@dataclass(frozen=True)
class Family:
    """A family of random tasks with what was measured on it: ``pinned[method]`` =
    (optima reached, FEASIBLE answers) over the ``counted`` tasks (``population`` of
    them), ``optimal(value, best)`` saying when an answer is at the optimum."""

    name: str
    seeds: range
    make: Callable
    brute: Callable  # task -> (optimum or None, sequence)
    counted: Callable  # (task, brute-force sequence) -> bool, for feasible tasks
    population: int
    pinned: dict
    optimal: Callable
    mode_ir: bool = False  # the relaxation is the lowered mode MILP

    def solve(self, task, method: str):
        ir = lower(task).ir if self.mode_ir else None
        return OsqpBackend().solve(ir, task, SolveOptions(solver=method))


FAMILIES = {f.name: f for f in (
    # measured on 24 seeds: 23 feasible tasks, 22 of them one-pulse; the improved method
    # reaches the optimum on all 22, the faithful one on 9 (it rounds 14 into the box)
    Family("onoff", range(24), random_onoff_task, brute.brute_force, one_pulse, 22,
           {"improved": (22, 22), "faithful": (9, 14)}, optimal=lambda v, b: same(v, b)),
    # 23 feasible tasks; the improved method answers and reaches the optimum on all 23;
    # the faithful one rounds 10 into the box and reaches 1 optimum
    Family("three-level", range(24), random_three_level_task, brute.brute_force,
           lambda task, seq: True, 23, {"improved": (23, 23), "faithful": (1, 10)},
           optimal=lambda v, b: same(v, b)),
    # 10 feasible tasks (energy drawn or maximise the final storage voltage)
    Family("modes", range(10), random_circuit_task, mode_tasks.brute_force,
           lambda task, seq: True, 10, {"improved": (10, 10), "faithful": (9, 9)},
           optimal=lambda v, b: dp_same(v, b), mode_ir=True),
)}


@lru_cache(maxsize=None)
def outcomes(name: str) -> list:
    """(seed, task, brute-force optimum, its sequence, {method: Solution}) per seed."""
    fam = FAMILIES[name]
    out = []
    for seed in fam.seeds:
        task = fam.make(seed)
        best, seq = fam.brute(task)
        out.append((seed, task, best, seq, {m: fam.solve(task, m) for m in METHODS}))
    return out


def independent_check_ok(task, seq) -> bool:
    """The pipeline's independent check (re-simulation of the plant)."""
    return check(task, seq).ok




@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("family", FAMILIES)
def test_answers_are_legal_inside_checked_and_never_better_than_brute_force(family, method):
    for seed, task, best, _, sols in outcomes(family):
        sol, sw = sols[method], task
        assert sol.status in (Status.FEASIBLE, Status.ERROR), (seed, sol.status)
        assert sol.solver == method
        if sol.status == Status.ERROR:
            assert NO_ROUNDING in sol.message and sol.levels is None
            if "closest_modes" in sol.info:  # the closest rounding is legal
                assert sw.legal([sw.mode_index(m) for m in sol.info["closest_modes"]]), seed
            continue
        seq = [int(m) for m in sol.levels]
        assert len(seq) == sw.steps and sw.legal(seq), seed
        if sw.charge_limit is not None:
            assert sw.sequence_cost(seq)["charges"] <= sw.charge_limit
        for load_row_signal, row in zip(sw.final_signals(seq), [r for ld in sw.loads for r in ld.final]):
            slack = 1e-9 * max(abs(row.lo), abs(row.hi))
            assert row.lo - slack <= load_row_signal <= row.hi + slack, seed
        assert independent_check_ok(task, seq), seed
        assert best is not None  # a feasible answer exists, so brute force found one
        assert sol.objective == pytest.approx(sw.objective_value(seq), rel=1e-12)
        if sw.sense == "maximize":
            assert sol.objective <= best + 1e-9 * max(1.0, abs(best)), seed
        else:
            assert sol.objective >= best * (1 - 1e-9) - 1e-15, seed


@pytest.mark.parametrize("family", FAMILIES)
def test_measured_optima_counts(family):
    fam = FAMILIES[family]
    counted = [(task, best, sols) for _, task, best, seq, sols in outcomes(family)
               if best is not None and fam.counted(task, seq)]
    assert len(counted) == fam.population
    for method, (optima, feasible) in fam.pinned.items():
        answered = [(b, s[method]) for _, b, s in counted if s[method].status == Status.FEASIBLE]
        assert len(answered) == feasible, method
        assert sum(fam.optimal(s.objective, b) for b, s in answered) == optima, method


def test_improved_is_never_worse_than_faithful_on_the_on_off_tasks():
    for seed, task, _, _, sols in outcomes("onoff"):
        if sols["faithful"].status == Status.FEASIBLE:
            assert sols["improved"].status == Status.FEASIBLE, seed
            assert sols["improved"].objective <= sols["faithful"].objective * (1 + 1e-12), seed
    assert any(s["faithful"].status == Status.ERROR for *_, s in outcomes("onoff"))


@pytest.mark.parametrize("family,relaxation,modes", [
    ("onoff", "on-off (u in [0, 1])", 2), ("three-level", "edge flows", 3),
    ("modes", "mode IR (indicators in [0, 1])", 7)])
def test_the_relaxation_follows_the_task(family, relaxation, modes):
    info = next(s["improved"].info for *_, s in outcomes(family) if s["improved"].status == Status.FEASIBLE)
    assert info["relaxation"] == relaxation and info["modes"] == modes
    assert {t.objective for _, t, *_ in outcomes("modes")} == {"energy", "final"}


# ---------------------------------------------------------------- info and the gap

def _gap_cases():
    onoff = brute.make_task(16, [(0, 0.3, 0.03), (1, 0.0, 50.0)])
    circuit = random_circuit_task(3)
    return {"onoff": (onoff, None, "enumerate"),
            "modes": (circuit, lower(circuit), "enumerate (exact DP)")}


@pytest.mark.parametrize("kind", ["onoff", "modes"])
def test_info_reports_weights_iterations_method_and_the_gap(kind):
    task, lowered, reference = _gap_cases()[kind]
    ir = lowered.ir if lowered is not None else None
    sol = get_backend("osqp").solve(ir, task, SolveOptions())
    assert sol.status == Status.FEASIBLE and sol.solver == "improved"
    info = sol.info
    assert info["method"] == "improved" and info["weights"]["w1"] == [0.1, 1.0, 10.0]
    assert all(it["qp_solves"] >= 1 for it in info["iterations"].values())
    assert "reference" not in info  # no back end runs another one
    gap = reference_gap(task, lowered, sol, SolveOptions())
    assert gap["reference"] == reference and gap["reference_s"] >= 0.0
    sign = -1.0 if task.sense == "maximize" else 1.0
    ref = gap["reference_objective"]
    assert gap["gap"] == pytest.approx(sign * (sol.objective - ref) / abs(ref), abs=1e-12)
    assert gap["gap"] >= -1e-9
    faithful = get_backend("osqp").solve(ir, task, SolveOptions(solver="faithful"))
    assert faithful.info["method"] == "faithful" and faithful.info["weights"]["w1"] == 1.0
    assert "rounded_violation" in faithful.info and faithful.status != Status.OPTIMAL
    assert reference_gap(task, lowered, sol, SolveOptions(reference=False)) == {"reference": "off"}


def test_gap_against_highs_when_enumeration_is_too_large():
    task = brute.make_task(40, [(0, 0.3, 0.02), (1, 0.0, 30.0)])  # 2^20 half paths > 2^16
    lowered = lower(task)
    sol = get_backend("osqp").solve(lowered.ir, task, SolveOptions())
    assert sol.status == Status.FEASIBLE
    gap = reference_gap(task, lowered, sol, SolveOptions())
    assert gap["reference"] == "highs" and gap["gap"] >= -1e-9
    assert sol.objective == pytest.approx(gap["reference_objective"] * (1 + gap["gap"]))
    without_ir = reference_gap(task, None, sol, SolveOptions())
    assert "gap" not in without_ir and without_ir["reference"].startswith("none")


def test_minimize_switches_on_a_circuit_reaches_brute_force():
    # the objective of the IR's switches pass, recounted as mode changes
    for seed in (3, 5):
        task = replace(mode_tasks.random_mode_task(seed, 4), objective="switches", sense="minimize",
                       objective_node=None, energy_convention="drawn")
        best, _ = mode_tasks.brute_force(task)
        lowered = lower(task)
        sol = get_backend("osqp").solve(lowered.ir, task, SolveOptions())
        assert sol.status == Status.FEASIBLE and sol.objective == best == 2.0
        assert reference_gap(task, lowered, sol, SolveOptions())["gap"] == 0.0


# ---------------------------------------------------------------- refusals and failures

def test_refusals_incomplete_onoff_circuit_without_ir_unknown_method():
    g = brute.onoff_graph()
    g.remove_edge("on", "off")
    with pytest.raises(BackendRefused, match="every transition"):
        get_backend("osqp").solve(None, brute.make_task(6, [(0, 0.1, 0.05)], graph=g), SolveOptions())
    # a circuit with a continuous state without its MILP IR is refused, naming enumerate
    with pytest.raises(BackendRefused, match="mode MILP.*--backend enumerate"):
        get_backend("osqp").solve(None, mode_tasks.seven_mode_task(), SolveOptions())
    with pytest.raises(BackendRefused, match="methods"):
        get_backend("osqp").solve(None, brute.make_task(6, [(0, 0.1, 0.05)]), SolveOptions(solver="gurobi"))


def test_eq_3_12_on_a_dynamic_circuit_is_refused_naming_enumerate():
    import pzc

    text = (EXAMPLES / "recovery_dynamic.pzs").read_text()
    head, tail = text.split("task least_energy", 1)
    tail = tail.replace("energy   drawn", "energy   quadratic", 1)
    spec = pzc.loads(head + "task least_energy" + tail)
    with pytest.raises(BackendRefused, match="--backend enumerate"):
        pzc.compile(spec, "least_energy", backend="osqp")


def test_unreachable_box_is_an_error_not_infeasible():
    task = brute.make_task(8, [(0, 5.0, 0.01)])  # far beyond reach in 0.8 ms
    sol = get_backend("osqp").solve(None, task, SolveOptions())
    assert sol.status == Status.ERROR and NO_ROUNDING in sol.message


# ---------------------------------------------------------------- the examples

@dataclass(frozen=True)
class Example:
    file: str
    task: str
    energy_J: float
    rel: float
    charges: int
    reference: str
    reference_objective: Optional[float]
    gap: float
    tightening: Optional[list]


EXAMPLES_PINNED = {
    # the optimum itself (gap 0 against enumerate)
    "table21-loose": Example("table21.pzs", "loose", 4.000533e-7, 1e-6, 1, "enumerate", None, 0.0,
                             None),
    # 707.84 nJ with two external chargings; the optimum (enumerate) is 400 nJ with one:
    # the heuristic does not reach it here (docs/osqp.md), and the solve with at most one
    # charging finds no sequence inside the box
    "recovery_micro": Example("recovery_micro.pzs", "recovery", 7.0784e-7, 1e-9, 2, "enumerate",
                              4e-7, 0.7696, [{"charge_limit": 1, "w1": [0.1, 1.0, 10.0],
                                              "found": False}]),
    # 800 nJ (two chargings' worth) against the DP's 400 nJ optimum; the answer closes the
    # supply three times and the solve with at most two (the sweep's best w1) finds none
    "recovery_dynamic": Example("recovery_dynamic.pzs", "least_energy", 8e-7, 1e-9, 3,
                                "enumerate (exact DP)", 4e-7, 1.0,
                                [{"charge_limit": 2, "w1": 0.1, "found": False}]),
}


#: the slowest pinned example (its tightening sweep alone is most of a minute under load);
#: recovery_dynamic keeps the same path, a circuit with modes whose tightening finds
#: nothing, in the default suite
SLOW_EXAMPLES = {"recovery_micro"}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_EXAMPLES else n
                                  for n in EXAMPLES_PINNED])
def test_cli_compile_osqp_example_json(name):
    ex = EXAMPLES_PINNED[name]
    code, out, err = run_cli("compile", "--backend", "osqp", f"examples/{ex.file}", "--task", ex.task,
                             "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["backend"] == "osqp" and doc["solver"] == "improved"  # its own answer
    assert doc["status"] == "feasible" and doc["checked"] is True
    assert doc["charges"] == ex.charges and doc["energy_J"] == pytest.approx(ex.energy_J, rel=ex.rel)
    info = doc["solver_info"]  # the method's own report and the gap reach the JSON
    assert info["method"] == "improved" and info["weights"]["w1"] == [0.1, 1.0, 10.0]
    assert info["reference"] == ex.reference
    assert info["gap"] == pytest.approx(ex.gap, rel=1e-6, abs=1e-9)
    if ex.reference_objective is not None:
        assert info["reference_objective"] == pytest.approx(ex.reference_objective, rel=1e-9)
    assert info.get("tightening") == ex.tightening
    if doc.get("certificate"):  # a circuit with modes: no certificate replaces the answer
        assert doc["certificate"]["proved_by"] is None and all(doc["final_inside"].values())


#: measured on seeds 100..111 (N = 6, 7, 8) against the exact mode DP: optima / feasible
LONG_IMPROVED = (12, 12)
LONG_FAITHFUL = (3, 3)


@pytest.mark.slow
def test_longer_random_circuit_tasks_against_the_exact_dp():
    from pzc.solvers.dp_circuit import solve_circuit as solve_modes

    be = get_backend("osqp")
    counts = {"faithful": [0, 0], "improved": [0, 0]}
    for seed in range(100, 112):
        task = random_circuit_task(seed, 6 + seed % 3)
        ref = solve_modes(task)
        assert ref.status == Status.OPTIMAL
        lowered = lower(task)
        for method in counts:
            sol = be.solve(lowered.ir, task, SolveOptions(solver=method))
            assert sol.status in (Status.FEASIBLE, Status.ERROR)
            if sol.status == Status.FEASIBLE:
                assert task.legal(sol.levels)
                assert reference_gap(task, lowered, sol, SolveOptions())["gap"] >= -1e-9
                counts[method][1] += 1
                counts[method][0] += dp_same(sol.objective, ref.objective)
    assert tuple(counts["improved"]) == LONG_IMPROVED
    assert tuple(counts["faithful"]) == LONG_FAITHFUL


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 3), st.integers(1, 4), st.integers(0, 2 ** 32 - 1))
def test_best_path_is_the_brute_force_maximum(modes, steps, seed):
    """The rounding of both OSQP methods (pzc.solvers.penalty.best_path): the legal path
    from the initial mode with the largest summed score, against every sequence (when no
    path is legal, any answer scores -inf)."""
    from pzc.solvers.penalty import best_path

    rng = np.random.default_rng(seed)
    step = np.where(rng.random((modes, modes)) < 0.7, rng.normal(size=(modes, modes)), -np.inf)
    z, init = rng.normal(size=(steps, modes)), int(rng.integers(modes))

    def score(seq):
        prev = (init, *seq[:-1])
        return sum(step[a, b] + z[k, b] for k, (a, b) in enumerate(zip(prev, seq)))

    best = max(score(seq) for seq in itertools.product(range(modes), repeat=steps))
    found = best_path(step, init, z)
    assert len(found) == steps and score(tuple(found)) == pytest.approx(best)

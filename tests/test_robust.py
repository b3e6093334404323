"""Robust sequences (thesis 2.5.1-2.5.2, Fig 2.8, eqs 2.13-2.14) and examples/robust.pzs."""
from __future__ import annotations

import json
import re
from dataclasses import replace

import numpy as np
import pytest

import pzc
import pzc.pipeline as api
from conftest import EXAMPLES, run_cli
from pzc.analysis.robust import run_robust, worst_cases
from pzc.analysis.robust.family import batch_zoh, family_for, physical_batch
from pzc.check import recursion
from pzc.task.discretize import plant_for, zoh

EXAMPLE = EXAMPLES / "robust.pzs"


@pytest.fixture(scope="module")
def spec():
    return api.load(EXAMPLE)


@pytest.fixture(scope="module")
def sim(spec):
    return run_robust(spec, spec.tasks["sim"])


def _on_system(spec, task, theta, inputs):
    """Final signals re-simulated on the perturbed actuator through the compiler's own
    discretisation (independent of the batched eigen-decomposition)."""
    fam = family_for(spec, task)
    out = []
    for load, u in zip(fam.loads, inputs):
        values = {p.field: t for p, t in zip(fam.box.params, theta) if p.actuator == load.actuator.name}
        plant = plant_for(replace(load.actuator, **values), task.sample)
        from pzc.task.from_levels import initial_state

        out.append(plant.S @ recursion(plant, initial_state(plant, load.start), u)[-1])
    return out


def test_batched_zoh_equals_scipy(spec):
    fam = family_for(spec, spec.tasks["sim"])
    thetas = fam.box.sample(np.random.default_rng(3), 20)
    Ac, Bc = physical_batch(spec.actuators["leg"], fam.box, thetas)
    A, B = batch_zoh(Ac, Bc, 1e-4)
    for i in range(len(thetas)):
        Ad, Bd = zoh(Ac[i], Bc[i], 1e-4)
        assert np.allclose(A[i], Ad, rtol=1e-10, atol=1e-13)
        assert np.allclose(B[i], Bd, rtol=1e-10, atol=1e-16)


def test_worst_case_search_beats_corners_and_samples(spec):
    """The maximisation must find at least the worst of the corners and of many random
    systems (it is started from the worst corner and refines from there)."""
    fam = family_for(spec, spec.tasks["sim"])
    u = [np.r_[np.zeros(8), np.full(4, 20.0), np.zeros(8)]]
    found = worst_cases(fam, u, 4, np.random.default_rng(0))
    best = found[0][1]
    assert best >= fam.violations(fam.box.corners(), u).max() - 1e-12
    assert best >= fam.violations(fam.box.sample(np.random.default_rng(1), 3000), u).max() - 1e-9


def test_sim_is_robust_with_two_chargings(spec, sim):
    """Table 2.1 system, +-10 % on J, b, k, 0.3 +- 0.0315 rad: the robust sequence needs a
    second charging. The number of rounds is not pinned: it depends on which of several
    equally cheap sequences the MILP returns (see test_round_count_depends_only_on_ties)."""
    assert sim.status == "robust"
    assert len(sim.rounds) <= 4
    assert sim.rounds[-1].objective == pytest.approx(800.0667e-9, rel=1e-5)
    assert sim.monte_carlo.inside == sim.monte_carlo.samples == 500
    assert sim.monte_carlo.worst_violation == pytest.approx(0.9055, abs=1e-4)
    # every worst-case system, re-simulated independently, ends inside the box
    for theta in sim.worst_systems:
        theta_N = _on_system(spec, spec.tasks["sim"], theta, sim.inputs)[0][0]
        assert abs(theta_N - 0.3) <= 0.0315 * (1 + 1e-6)
    # the gain corners (all three fields -10 % / +10 %) are among the worst cases
    rel = np.array([[v["relative"] for v in sim.family.box.describe(t).values()] for t in sim.worst_systems])
    assert any(np.allclose(r, 0.1) for r in rel) and any(np.allclose(r, -0.1) for r in rel)


def test_nominal_sequence_is_not_robust(spec, sim):
    """Round 1's nominal optimum (one pulse, 400.05 nJ) misses the box on some system:
    the loop is doing work, not passing a sequence that was robust anyway."""
    assert sim.rounds[0].objective == pytest.approx(400.0533e-9, rel=1e-6)
    assert sim.rounds[0].worst_violation > 1.04


def _one_pulse(start: int) -> np.ndarray:
    return np.r_[np.zeros(start, int), np.ones(4, int), np.zeros(16 - start, int)]


@pytest.mark.parametrize("start", [7, 9])
def test_round_count_depends_only_on_ties(spec, monkeypatch, start):
    """The nominal problem has tied optima: a 0.4 ms pulse from 0.5 to 1.0 ms costs the
    same 400.0533 nJ (one charging plus four steps of leakage) and meets the nominal box.
    HiGHS 1.16.0 returned the pulse from 0.9 ms (robust after 3 rounds), 1.16.1 the one
    from 0.7 ms (4 rounds): started from either, the loop ends at the same robust design."""
    from pzc.analysis.robust.solve import ScenarioSolver

    real = ScenarioSolver.solve

    def first_round_pulse(self, systems):
        found = real(self, systems)
        if systems or found is None:
            return found
        sol, seq, _ = found
        assert sol.objective == pytest.approx(400.0533e-9, rel=1e-6)
        return sol, _one_pulse(start), self.inputs(_one_pulse(start))

    monkeypatch.setattr(ScenarioSolver, "solve", first_round_pulse)
    out = run_robust(spec, spec.tasks["sim"])
    assert out.status == "robust" and len(out.rounds) <= 4
    assert out.rounds[-1].objective == pytest.approx(800.0667e-9, rel=1e-5)
    assert out.monte_carlo.inside == 500


def _slow_machine(monkeypatch, seconds_per_solve: float) -> None:
    """Every solve "takes" ``seconds_per_solve`` of wall clock: one given a smaller time
    limit stops as HiGHS does at its limit, without an answer (the machine under load
    of issue 11, where a 5 s limit cut the diagnosis short)."""
    from pzc.ir import Solution, Status

    real = api.solve

    def solve(compiled, backend="highs", options=api.SolveOptions()):
        if options.time_limit is not None and options.time_limit < seconds_per_solve:
            return Solution(Status.ERROR, message="time limit reached before a feasible solution "
                            "was found", solve_s=options.time_limit), None
        return real(compiled, backend, options)

    monkeypatch.setattr(api, "solve", solve)


def test_sim_infimum_bracket_is_the_same_on_a_slow_machine(spec, monkeypatch):
    """0.03 rad is the infimum (pure gain corner): infeasible in round 3 or 4 and the
    least tolerance scale lies in (1, 2^(1/256)] = (1, 1.0027], the bracket an idle
    machine gets, also when every solve takes a minute: what decides it is the verdicts
    and a node budget, not a clock. (The first round has tied optima; HiGHS started from
    the one-pulse warm start returns another one than without, and the loop needs a
    round more to the same verdict.)"""
    _slow_machine(monkeypatch, 60.0)
    out = run_robust(spec, spec.tasks["sim_infimum"])
    assert out.status == "infeasible" and len(out.rounds) in (3, 4)
    assert out.bracket.infeasible_at == 1.0
    assert out.bracket.feasible_at == pytest.approx(2 ** (1 / 256), rel=1e-12)
    assert out.tolerance_scale == out.bracket.feasible_at
    assert out.bracket.cut_short == "" and out.bracket.solves == 9
    assert "scaled by 1.003 (infeasible at 1)" in out.note and "cut short" not in out.note


TIGHT = """
actuator leg { inertia 1.4e-12 kg*m^2 +- 10 %  damping 3.4e-11 N*m*s/rad +- 10 %
               stiffness 3.2e-6 N*m/rad +- 10 %  gain 8e-8 N*m/V  capacitance 1 nF }
circuit onoff { supply 20 V level off 0 V level on 20 V off -> on charge on -> off drain }
task tight { actuator leg circuit onoff sample 0.1 ms horizon 1 ms
             final theta 0.2 rad +- 0.005 rad minimize energy robust samples 100 }
"""


def test_tolerance_bracket_json_says_which_end_is_a_bound():
    """+-0.005 rad against a +-10 % gain spread: infeasible in round 2; the bisection
    proves 4x infeasible (the lower bound for the whole box) and finds 4.011x enough for
    the worst cases found."""
    bracket = pzc.compile(api.loads(TIGHT), "tight").robust["tolerance_bracket"]
    assert bracket["infeasible_at"] == bracket["lower_bound_for_the_box"] == 4.0
    assert bracket["feasible_at"] == pytest.approx(4 * 2 ** (1 / 256), rel=1e-12)
    assert bracket["cut_short"] is None and bracket["node_budget_per_solve"] == 20_000


def test_tolerance_bracket_cut_by_the_safety_net_says_so(tmp_path, monkeypatch, capsys):
    """A machine so slow that the wall-clock safety net stops a feasibility solve: the
    bracket found so far is reported, and JSON and text say the search was cut short."""
    from pzc.analysis.robust.solve import DIAGNOSIS_SAFETY_S
    from pzc.cli import main

    _slow_machine(monkeypatch, 10 * DIAGNOSIS_SAFETY_S)
    robust = pzc.compile(api.loads(TIGHT), "tight").robust
    assert robust["status"] == "infeasible"
    assert robust["tolerance_bracket"]["infeasible_at"] == 1.0
    assert robust["tolerance_bracket"]["feasible_at"] is None is robust["tolerance_scale"]
    assert robust["tolerance_bracket"]["cut_short"].startswith(
        f"the wall-clock safety net ({DIAGNOSIS_SAFETY_S:g} s per solve) at scale 2")
    spec_file = tmp_path / "tight.pzs"
    spec_file.write_text(TIGHT)
    assert main(["compile", str(spec_file)]) == 1
    out = capsys.readouterr().out
    assert "more than 1x the tolerances; the search was cut short by the wall-clock safety net" in out
    assert "least tolerance scale: infeasible at 1 (a lower bound for the whole box)" in out


def test_recovery_circuit_is_robust_with_one_charging(spec):
    """Case 2 (modes): the worst cases are the ends of the stiffness range and one
    charging still suffices."""
    out = run_robust(spec, spec.tasks["recovery"])
    assert out.status == "robust" and len(out.rounds) == 2
    rel = sorted(v["leg3.stiffness"]["relative"] for v in map(out.family.box.describe, out.worst_systems))
    assert rel == pytest.approx([-0.05, 0.05], abs=1e-9)
    assert out.rounds[-1].objective == pytest.approx(400e-9, rel=1e-9)
    assert out.monte_carlo.inside == out.monte_carlo.samples


@pytest.mark.slow
def test_mems_joint_twenty_percent_stiffness(spec):
    """Section 2.6.2: 0.15 +- 0.03 rad, 0 +- 1 rad/s at 4 ms over 127.906..190.476 V/rad."""
    out = run_robust(spec, spec.tasks["mems"])
    assert out.status == "robust" and len(out.rounds) == 4
    assert out.rounds[-1].objective == pytest.approx(1600.23e-9, rel=1e-4)
    assert out.monte_carlo.inside == out.monte_carlo.samples


def test_cli_json_and_plot(tmp_path):
    png = tmp_path / "robust.png"
    code, out, err = run_cli("compile", EXAMPLE, "--task", "sim", "--json", "--plot", png)
    assert code == 0, err
    data = json.loads(out)
    assert data["robust"]["status"] == "robust"
    assert len(data["robust"]["rounds"]) <= 4
    assert data["robust"]["rounds"][-1]["objective"] == pytest.approx(800.0667e-9, rel=1e-5)
    assert data["robust"]["monte_carlo"]["fraction_inside"] == 1.0
    assert data["charges"] == 2 and data["checked"]
    assert png.stat().st_size > 10_000


def test_cli_text_and_refused_backend():
    code, out, _ = run_cli("compile", EXAMPLE, "--task", "sim")
    assert code == 0
    assert re.search(r"robust design \(thesis Fig 2\.8\): robust after [34] round\(s\)", out)
    assert "500 inside the boxes (100.0 %)" in out
    code, _, err = run_cli("compile", EXAMPLE, "--task", "sim", "--backend", "osqp")
    assert code != 0 and "exact MILP back end" in err
    assert "Traceback" not in err


def test_minimize_error_runs_robust_on_the_exact_osqp_branch_and_bound():
    """A quadratic objective: the osqp branch and bound (exact, on the IR that holds the
    scenario rows) is accepted for robust rounds; the heuristic osqp is not."""
    spec = api.loads("""
actuator leg { inertia 1.4e-12 kg*m^2 +- 10 %  damping 3.4e-11 N*m*s/rad
               stiffness 3.2e-6 N*m/rad  gain 8e-8 N*m/V  capacitance 1 nF }
circuit onoff { supply 20 V level off 0 V level on 20 V off -> on charge on -> off drain }
task r { actuator leg circuit onoff sample 0.1 ms horizon 1 ms
         final theta 0.2 rad +- 0.05 rad minimize error robust }""")
    result = pzc.compile(spec, "r", backend="osqp")
    assert result.ok and result.robust["status"] == "robust"
    assert result.robust["monte_carlo"]["inside"] == 500
    assert result.solver == "bnb" and result.status == "optimal"


def test_recovery_levels_case_one_is_robust(spec):
    """Case 1 (fixed intermediate levels): the scenario rows act on the level indicators."""
    out = run_robust(spec, spec.tasks["recovery_levels"])
    assert out.status == "robust" and [r.systems for r in out.rounds] == [0, 1, 2]
    assert out.rounds[0].objective == pytest.approx(400e-9, rel=1e-9)
    assert out.rounds[-1].objective == pytest.approx(646.24e-9, rel=1e-5)
    rel = sorted(d["joint.stiffness"]["relative"] for d in map(out.family.box.describe, out.worst_systems))
    assert rel == pytest.approx([-0.03, 0.03], abs=1e-9)

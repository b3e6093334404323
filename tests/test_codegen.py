"""`pzc codegen` (issue 14): the law, its C build with the host gcc and its exactness.

A small family (the Table 3.2 leg on on-off control, 12 steps) keeps the default suite
fast; examples/onboard_micro.pzs itself runs in the slow test.
"""
from __future__ import annotations

import itertools
import json
import shutil

import numpy as np
import pytest

from pzc import pipeline
from pzc.codegen import generate
from pzc.codegen.family import at_state, state_box
from pzc.codegen.law import build_law, first_feasible, reference_tables
from tests.conftest import EXAMPLES, run_cli

SPEC = """
actuator leg {
    inertia     1.4e-12 kg*m^2
    damping     2.7e-10 N*m*s/rad
    stiffness   4.4e-6 N*m/rad
    gain        2.8e-8 N*m/V
    capacitance 1 nF
    leakage     3 GOhm
}
circuit onoff {
    supply 20 V
    level off 0 V
    level on  20 V
    off -> on  charge
    on  -> off drain
}
task small {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  1.2 ms
    final    theta 0.05 rad +- 0.002 rad
    final    omega 0 rad/s +- 20 rad/s
    minimize energy
    energy   quadratic
    family   { theta -0.001 .. 0.001 rad; omega -1 .. 1 rad/s }
}
task nofamily {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  1.2 ms
    final    theta 0.05 rad +- 0.002 rad
    minimize energy
}
"""


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("codegen") / "small.pzs"
    path.write_text(SPEC)
    return path


@pytest.fixture(scope="module")
def small(spec_file):
    spec = pipeline.load(spec_file)
    t = spec.tasks["small"]
    task = pipeline.switched_task(spec, t)
    return task, state_box(t, task)


def test_reference_is_the_brute_force_optimum(small):
    """The exact reference (every sequence that can meet the box from the box) gives the
    brute-force optimum over all 2^n sequences at random states and steps."""
    task, box = small
    rng = np.random.default_rng(3)
    ks = [0, 3, 7]
    ref, maps = reference_tables(task, box, ks)
    for k in ks:
        n = task.steps - k
        seqs = np.array(list(itertools.product(range(2), repeat=n)))
        for x in box.sample(4, rng):
            for p in (0, 1):
                x[box.plant] = task.modes[p].b[0]
                sub = at_state(task, box, x, k, p)
                lo = np.array([r.lo for r in sub.actuators[0].final]) - 1e-9
                hi = np.array([r.hi for r in sub.actuators[0].final]) + 1e-9
                costs = [sub.objective_value(s) for s in seqs
                         if np.all((lo <= (f := sub.final_signals(s))) & (f <= hi))]
                best = first_feasible(ref[(k, p)], (maps[k] @ x)[None, :])[0]
                if not costs:
                    assert best < 0
                else:
                    assert ref[(k, p)].cost[best] == pytest.approx(min(costs), rel=1e-12)


def test_small_law_is_proved_exact_and_matches_the_reference(small):
    task, box = small
    law = build_law(task, box, max_candidates=10_000)
    assert law.exact and law.sequences <= law.stats["relevant"]
    ref, maps = reference_tables(task, box, range(task.steps))
    rng = np.random.default_rng(5)
    for k in range(task.steps):
        for x in box.sample(50, rng):
            x[box.plant] = 20.0 * rng.integers(2)
            p = law.prev_mode(x)
            best = first_feasible(ref[(k, p)], (maps[k] @ x)[None, :])[0]
            a, plan = law.decide(k, x)
            assert (a < 0) == (best < 0)
            if a >= 0:
                sub = at_state(task, box, x, k, p)
                assert sub.objective_value(plan) == pytest.approx(ref[(k, p)].cost[best], rel=1e-12)


@pytest.mark.parametrize("fmt", ["double", "float32"])
def test_generate_builds_and_checks_the_c_law(spec_file, tmp_path, fmt):
    out = tmp_path / "law"
    gen = generate(spec_file, "small", out, fmt=fmt, points=2000)
    assert sorted(p.name for p in out.iterdir()) == ["certificate.json", "main.c", "pzc_law.c", "pzc_law.h"]
    cert = json.loads((out / "certificate.json").read_text())
    ex = cert["exactness"]
    assert cert["format"] == fmt and cert["actions"] == ["off", "on"]
    assert cert["state"] == ["leg.theta", "leg.omega", "onoff.u"]
    assert ex["points"] >= 2000
    assert ex["exact_share"] == 1.0 and ex["worst_energy_gap"] == 0.0
    assert ex["final_box_met_share"] == 1.0
    assert ex["cross_checked_with_enumerate"]["agreed"] == ex["cross_checked_with_enumerate"]["points"]
    assert gen.ok and cert["table_bytes"] <= 16 * 1024
    c = (out / "pzc_law.c").read_text()
    assert "malloc(" not in c and "#include <math.h>" not in c and "#include <stdlib.h>" not in c
    assert [p.name for p in tmp_path.iterdir()] == ["law"]  # no temporary directory left


def test_cli_codegen_prints_the_summary(spec_file, tmp_path):
    code, out, err = run_cli("codegen", spec_file, "--task", "small", "--out", tmp_path / "o",
                             "--format", "q15", "--law", "open-loop")
    assert code in (0, 1), err
    assert "law of task 'small' (open-loop, q15)" in out
    assert (tmp_path / "o" / "pzc_law.h").read_text().count("typedef int16_t pzc_real;") == 1


def test_max_bytes_exceeded_leaves_no_directory(spec_file, tmp_path):
    code, out, err = run_cli("codegen", spec_file, "--task", "small", "--out", tmp_path / "o",
                             "--max-bytes", "100")
    assert code == 2 and out == ""
    assert "error[E-law-size]" in err and "over --max-bytes 100" in err
    assert list(tmp_path.iterdir()) == []


def test_missing_gcc_is_a_clear_failure(spec_file, tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    code, out, err = run_cli("codegen", spec_file, "--task", "small", "--out", tmp_path / "o")
    assert code == 1 and "no host C compiler (gcc)" in err
    assert list(tmp_path.iterdir()) == []


def test_task_without_family_is_refused(spec_file, tmp_path):
    code, _, err = run_cli("codegen", spec_file, "--task", "nofamily", "--out", tmp_path / "o")
    assert code == 2 and "has no `family` block" in err
    assert list(tmp_path.iterdir()) == []


def test_case2_is_refused_with_a_message(tmp_path):
    """A circuit with a continuous state (thesis Case 2) is not generated yet: said, not guessed."""
    text = (EXAMPLES / "recovery_dynamic.pzs").read_text().replace(
        "    minimize energy\n    energy   drawn\n",
        "    minimize energy\n    energy   drawn\n"
        "    family { theta -0.001 .. 0.001 rad; omega -1 .. 1 rad/s; u 0 .. 1 V; us 0 .. 1 V }\n")
    spec = tmp_path / "case2.pzs"
    spec.write_text(text)
    code, _, err = run_cli("codegen", spec, "--task", "least_energy", "--out", tmp_path / "o")
    assert code == 2 and "a circuit with a continuous state (thesis Case 2)" in err
    assert [p.name for p in tmp_path.iterdir()] == ["case2.pzs"]


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["double", "float32"])
def test_onboard_micro_meets_the_issue_targets(tmp_path, fmt):
    gen = generate(EXAMPLES / "onboard_micro.pzs", "reach", tmp_path / "law", fmt=fmt)
    cert, ex = gen.certificate, gen.certificate["exactness"]
    assert cert["table_bytes"] <= 16 * 1024
    assert ex["points"] >= 10_000 and ex["exact_share_feasible"] >= 0.99
    assert ex["worst_energy_gap"] is not None and ex["worst_energy_gap"] <= 0.01
    assert ex["final_box_met_share"] == 1.0


def test_cost_pruning_keeps_the_optimum(small):
    """The cost bound, the merging of duplicates and the union dominance drop only
    sequences that are never the optimum: the pruned reference's optimum equals the
    unpruned generation's (every sequence that can meet the box) at random states."""
    from pzc.codegen import law as lawmod

    task, box = small
    rows, Phi, maps, lo, hi = lawmod.final_maps(task, box)
    _, _, lo_w, hi_w, V, E, pruned = lawmod.candidate_tails(task, box)
    full = lawmod.generate_tails(task, Phi, maps, lo_w, hi_w, box, V, E)
    assert sum(len(t.cost) for t in pruned.values()) < sum(len(t.cost) for t in full.values())
    rng = np.random.default_rng(11)
    feasible = 0
    for k in (0, 4, 9):
        z = box.sample(300, rng) @ maps[k].T
        for p in (0, 1):
            best = []
            for tails in (pruned[k], full[k]):
                cost = E[p, tails.first] + tails.cost
                ok = np.all((lo_w - tails.offset[None] <= z[:, None]) & (z[:, None] <= hi_w - tails.offset[None]),
                            axis=2)
                best.append(np.where(ok, cost[None, :], np.inf).min(axis=1))
            feasible += int(np.isfinite(best[1]).sum())
            np.testing.assert_allclose(best[0], best[1], rtol=1e-12)
    assert feasible > 300


def test_candidate_budget_refusal_exits_1(spec_file, tmp_path, monkeypatch):
    """Running out of the candidate budget is a refusal of the method (E-refused, exit 1),
    not bad input, as docs/diagnostics.md says."""
    from pzc.codegen import law as lawmod

    monkeypatch.setattr(lawmod, "MAX_PATHS", 3)
    monkeypatch.setattr(lawmod.generate_tails, "__defaults__",
                        (3,) + lawmod.generate_tails.__defaults__[1:])
    code, out, err = run_cli("codegen", spec_file, "--task", "small", "--out", tmp_path / "o")
    assert code == 1 and out == ""
    assert "error[E-refused]" in err and "candidate sequences from step" in err
    assert list(tmp_path.iterdir()) == []

"""`pzc codegen` (issue 14): the law, its C build with the host gcc and its exactness.

A small family (the Table 3.2 leg on on-off control, 12 steps) keeps the default suite
fast; examples/onboard_micro.pzs itself runs in the slow test.
"""
from __future__ import annotations

import itertools
import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from pzc import pipeline
from pzc.codegen import certificate, emulate, generate, toolchain
from pzc.codegen.family import at_state, state_box
from pzc.codegen.law import build_law, first_feasible, fixed_tube, reference_tables
from tests.conftest import EXAMPLES, run_cli

MEASURE_MISSING = toolchain.cross_missing_reason() or emulate.missing_reason()
needs_measurement = pytest.mark.skipif(MEASURE_MISSING is not None, reason=MEASURE_MISSING or "")
TARGETS = ("cortex-m0plus", "cortex-m4")

#: the micro on-off plant and circuit of the small laws (test_codegen_onboard.py too)
PLANT = """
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
"""
SPEC = PLANT + """task small {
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
    ref, maps = reference_tables(task, fixed_tube(task, box), ks)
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


@pytest.mark.parametrize("follows_loop,least_feasible", [(True, 300), (False, 50)])
def test_small_law_is_proved_exact_and_matches_the_reference(small, follows_loop, least_feasible):
    """Over the boxes of its tube at every step (corners and random points) the law
    decides as the exact reference: the closed loop's tube when the family declares a
    margin (here 0), the family box at every step when it declares none."""
    task, box = small
    box = replace(box, margin=np.zeros(box.size) if follows_loop else None)
    law = build_law(task, box, max_candidates=10_000)
    assert law.exact and law.sequences <= law.stats["relevant"]
    assert len(law.tube) == task.steps
    ref, maps = reference_tables(task, law.tube, range(task.steps))
    points, corners = law.verification_points(600, np.random.default_rng(5))
    assert corners == sum(len(step) * 4 for step in law.tube)
    feasible = 0
    for k, x in points:
        p = law.prev_mode(x)
        best = first_feasible(ref[(k, p)], (maps[k] @ x)[None, :])[0]
        a, plan = law.decide(k, x)
        assert (a < 0) == (best < 0)
        if a >= 0:
            feasible += 1
            sub = at_state(task, box, x, k, p)
            assert sub.objective_value(plan) == pytest.approx(ref[(k, p)].cost[best], rel=1e-12)
    assert feasible > least_feasible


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


def test_cli_codegen_prints_the_summary(spec_file, tmp_path, monkeypatch):
    monkeypatch.setattr(certificate, "EMULATION_BUDGET", 100_000)  # a prefix of the points
    code, out, err = run_cli("codegen", spec_file, "--task", "small", "--out", tmp_path / "o",
                             "--format", "q15", "--law", "open-loop")
    assert code in (0, 1), err
    assert "law of task 'small' (open-loop, q15)" in out
    assert (tmp_path / "o" / "pzc_law.h").read_text().count("typedef int16_t pzc_real;") == 1
    cert = json.loads((tmp_path / "o" / "certificate.json").read_text())
    for name in TARGETS:
        fig = cert["targets"][name]
        if MEASURE_MISSING:
            assert f"{name}: not measured ({MEASURE_MISSING})" in out
            continue
        assert (f"{name}: flash {fig['flash']:,} B, RAM {fig['ram']:,} B, instructions per decision "
                f"worst {fig['instructions_worst']:,} / mean {fig['instructions_mean']:,.0f} over "
                f"{fig['points']:,} emulated points") in out
        # the budget stops a target at the first point that reaches it
        n, mean, worst = fig["points"], fig["instructions_mean"], fig["instructions_worst"]
        assert n < cert["emulated_points"]["of"] and n * mean >= 100_000 > n * mean - worst


def tube_scale(cert: dict) -> list:
    """The q15 scales: each entry's magnitude over every box of the tube (the node: over
    the family box, every level), times 32768/32767."""
    names = list(cert["box"])
    mag = {n: max(abs(v) for v in cert["box"][n]) for n in names[len(names) - 1:]}
    for step in cert["tube"]:
        for b in step:
            for n, (lo, hi) in b["state"].items():
                mag[n] = max(mag.get(n, 0.0), abs(lo), abs(hi))
    return [mag[n] * 32768 / 32767 for n in names]


@needs_measurement
@pytest.mark.parametrize("fmt", ["float32", "q15"])
def test_generated_certificate_carries_the_measured_targets(spec_file, tmp_path, fmt):
    gen = generate(spec_file, "small", tmp_path / "law", fmt=fmt, points=1000)
    cert = json.loads((tmp_path / "law" / "certificate.json").read_text())
    assert cert == json.loads(json.dumps(gen.certificate))
    assert list(cert)[-2:] == ["targets", "measured_with"]
    points = cert["emulated_points"]
    assert points["of"] == cert["exactness"]["points"] >= 1000
    assert points["instruction_budget_per_target"] == certificate.EMULATION_BUDGET
    for name in TARGETS:
        fig = cert["targets"][name]
        assert "reason" not in fig
        assert fig["points"] == points["of"]  # a small law: every point within the budget
        assert fig["host_mismatches"] == 0  # the emulated decision is the host build's
        assert fig["flash"] >= fig["object"]["text"] >= cert["table_bytes"]
        assert fig["instructions_worst"] >= fig["instructions_mean"] > 10
        assert 0 < fig["stack_bytes_worst"] <= fig["ram"] < 1024
    assert (cert["targets"]["cortex-m4"]["instructions_worst"]
            < cert["targets"]["cortex-m0plus"]["instructions_worst"])
    tools = cert["measured_with"]
    assert "reason" not in tools and tools["arm-none-eabi-gcc"].startswith("arm-none-eabi-gcc")
    assert tools["unicorn"] and tools["gcc"]
    if fmt == "q15":  # the SI scales the state is encoded with (pzc_state_scale holds 1s)
        assert cert["state_scale"] == pytest.approx(tube_scale(cert), rel=1e-12)
    else:
        assert "state_scale" not in cert


def test_generation_without_the_cross_toolchain_says_why(spec_file, tmp_path, monkeypatch):
    monkeypatch.setattr(toolchain, "CROSS_PREFIX", "no-such-arm-")  # as if not installed
    reason = toolchain.cross_missing_reason()
    gen = generate(spec_file, "small", tmp_path / "law", fmt="float32", points=500)
    cert = json.loads((tmp_path / "law" / "certificate.json").read_text())
    assert gen.ok and cert["exactness"]["exact_share"] == 1.0
    nulls = {k: None for k in ("text", "data", "bss", "instructions_worst", "instructions_mean")}
    assert cert["targets"] == {name: {**nulls, "reason": reason} for name in TARGETS}
    tools = cert["measured_with"]
    assert tools["arm-none-eabi-gcc"] is None and tools["reason"]["arm-none-eabi-gcc"] == reason
    assert "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi" in reason


@pytest.mark.skipif(toolchain.cross_missing_reason() is not None,
                    reason=toolchain.cross_missing_reason() or "")
def test_generation_without_the_emulator_keeps_the_sizes(spec_file, tmp_path, monkeypatch):
    reason = "the Python package unicorn is not installed; install the emulator with pip install 'pzc[embedded]'"
    monkeypatch.setattr(emulate, "missing_reason", lambda: reason)
    generate(spec_file, "small", tmp_path / "law", fmt="float32", points=500)
    cert = json.loads((tmp_path / "law" / "certificate.json").read_text())
    for name in TARGETS:
        fig = cert["targets"][name]
        assert fig["text"] > 0 and fig["flash"] >= cert["table_bytes"]
        assert fig["instructions_worst"] is None and fig["instructions_mean"] is None
        assert fig["ram"] is None and fig["reason"] == reason
    assert cert["measured_with"]["unicorn"] is None
    assert cert["measured_with"]["reason"]["unicorn"] == reason


def test_max_bytes_exceeded_leaves_no_directory(spec_file, tmp_path):
    code, out, err = run_cli("codegen", spec_file, "--task", "small", "--out", tmp_path / "o",
                             "--max-bytes", "100")
    assert code == 2 and out == ""
    assert "error[E-law-size]" in err and "over --max-bytes 100" in err
    assert list(tmp_path.iterdir()) == []


def test_missing_gcc_is_a_clear_failure(spec_file, tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    code, out, err = run_cli("codegen", spec_file, "--task", "small", "--out", tmp_path / "o")
    assert code == 1 and "no host C compiler (gcc, or $CC)" in err
    assert list(tmp_path.iterdir()) == []


def test_the_check_builds_with_cc_as_the_measurement_does(spec_file, tmp_path, monkeypatch):
    """$CC names the host compiler of the exactness check too (toolchain.host_compiler)."""
    monkeypatch.setenv("CC", "no-such-cc")
    code, _, err = run_cli("codegen", spec_file, "--task", "small", "--out", tmp_path / "o")
    assert code == 1 and "no host C compiler (gcc, or $CC)" in err  # gcc is on PATH: $CC was used
    assert list(tmp_path.iterdir()) == []


def test_task_without_family_is_refused(spec_file, tmp_path):
    code, _, err = run_cli("codegen", spec_file, "--task", "nofamily", "--out", tmp_path / "o")
    assert code == 2 and "has no `family` block" in err
    assert list(tmp_path.iterdir()) == []


SPEC2 = """
actuator leg {
    inertia     1.4e-12 kg*m^2
    damping     2.7e-10 N*m*s/rad
    stiffness   4.4e-6 N*m/rad
    gain        2.8e-8 N*m/V
    capacitance 1 nF
}
circuit recovery {
    supply     20 V
    inductance 200 nH
    resistance 2 Ohm
    node u
    node us 1 nF
    mode w3 recover { exchange u us }
    mode w5 hold    { }
    mode w6 charge  { u = supply }
    mode w7 drain   { u = 0 V }
    initial w7
}
task small {
    actuator leg
    circuit  recovery
    sample   0.2 ms
    horizon  1.2 ms
    final    theta 0.1 rad +- 0.01 rad
    final    omega 0 rad/s +- 40 rad/s
    minimize energy
    energy   ENERGY
    family   { theta -0.002 .. 0.002 rad; omega -2 .. 2 rad/s; u 0 .. 2 V; us 0 .. 5 V }
}
"""


@pytest.fixture(scope="module", params=["drawn", "quadratic"])
def case2_file(tmp_path_factory, request):
    path = tmp_path_factory.mktemp("codegen2") / f"case2_{request.param}.pzs"
    path.write_text(SPEC2.replace("ENERGY", request.param))
    return path


def _brute_force(sub):
    """(cost, feasible) of every mode sequence of the remaining-horizon task, vectorised:
    the circuit run from the mode maps (eqs 3.16-3.17), the final signals (eq 2.7) and the
    energy recounted as SwitchedTask.step_energy counts it."""
    n, ld = sub.steps, sub.actuators[0]
    seqs = np.array(list(itertools.product(range(len(sub.modes)), repeat=n)))
    A = np.array([m.A for m in sub.modes])
    b = np.array([m.b for m in sub.modes])
    c = np.tile(sub.c0, (len(seqs), 1))
    s = np.tile(sub.free_response(ld)[[r.signal for r in ld.final]], (len(seqs), 1))
    phi = sub.input_map(ld)[[r.signal for r in ld.final]]
    energy = np.zeros(len(seqs))
    for i in range(n):
        m = seqs[:, i]
        energy += np.array([sub.charge_energy(int(mm), cc) for mm, cc in zip(m, c)])
        c = np.einsum("sij,sj->si", A[m], c) + b[m]
        s += phi[:, i][None, :] * c[:, [ld.node]]
    lo = np.array([r.lo for r in ld.final]) - 1e-9
    hi = np.array([r.hi for r in ld.final]) + 1e-9
    return energy, np.all((lo <= s) & (s <= hi), axis=1), seqs


def test_case2_reference_is_the_brute_force_optimum(case2_file):
    """Case 2 (a continuous node state): the exact reference (every sequence the interval
    screen keeps, merged by affine function) gives the optimum over all 4^n sequences,
    with the energy affine (drawn) or quadratic (eq 3.12) in the node voltages."""
    from pzc.codegen import law_affine

    spec = pipeline.load(case2_file)
    t = spec.tasks["small"]
    task = pipeline.switched_task(spec, t)
    box = state_box(t, task)
    ref, maps = law_affine.reference_tables(task, box, [0, 2])
    rng = np.random.default_rng(4)
    found = 0
    for k in (0, 2):
        for x in box.sample(3, rng):
            sub = at_state(task, box, x, k, task.mode_index(task.initial_mode))
            energy, ok, seqs = _brute_force(sub)
            idx, cost = law_affine.best_at(ref[k], maps[k], box, x[None, :])
            if not ok.any():
                assert idx[0] < 0
                continue
            found += 1
            assert cost[0] == pytest.approx(energy[ok].min(), rel=1e-9)
            assert sub.objective_value(ref[k].plans[idx[0]]) == pytest.approx(cost[0], rel=1e-9)
    assert found >= 3


@pytest.mark.parametrize("fmt", ["double", "float32"])
def test_case2_generate_builds_and_checks_the_c_law(case2_file, tmp_path, fmt):
    out = tmp_path / "law"
    seen = {}
    gen = generate(case2_file, "small", out, fmt=fmt, points=2000,
                   progress=lambda stage, done, total: seen.setdefault(stage, []).append((done, total)))
    assert {"law", "cells", "check"} <= set(seen)  # the progress bar's stages
    assert seen["cells"][-1][0] == seen["cells"][-1][1]
    cert = json.loads((out / "certificate.json").read_text())
    ex = cert["exactness"]
    assert cert["state"] == ["leg.theta", "leg.omega", "recovery.u", "recovery.us"]
    assert cert["actions"] == ["w3", "w5", "w6", "w7"]
    assert cert["pruning"]["proved_exact"] and ex["points"] >= 2000
    assert ex["exact_share"] == 1.0 and ex["worst_energy_gap"] == 0.0
    assert ex["final_box_met_share"] == 1.0 and ex["infeasible_points"] < ex["points"]
    assert ex["cross_checked_with_enumerate"]["agreed"] == ex["cross_checked_with_enumerate"]["points"] > 0
    c = (out / "pzc_law.c").read_text()
    assert "malloc(" not in c and "#include <math.h>" not in c
    assert ("Q (nodes x nodes)" in c or "Q (nodes x nodes)" in (out / "pzc_law.h").read_text()) \
        == ("quadratic" in case2_file.name)
    assert "pzc_cell_child" in c and gen.certificate["pruning"]["proved_exact"]


def test_case2_cells_keep_the_optimum(case2_file):
    """Step 5 of pzc.codegen.law_affine (the KD cells, their per-cell pruning and the
    candidates no cell keeps dropped) changes no decision's cost: the law's decide, which
    scans only the cell's candidates and stops at the cell's bound as the C law does,
    costs what the exact reference's optimum costs at random states of the box, and
    says "no feasible sequence" exactly where the reference does."""
    from pzc.codegen import law_affine

    spec = pipeline.load(case2_file)
    t = spec.tasks["small"]
    task = pipeline.switched_task(spec, t)
    box = state_box(t, task)
    law = law_affine.build_affine_law(task, box)
    assert law.exact and any(c.leaves > 1 for c in law.cells.values())
    assert law.sequences < law.stats["relevant"]
    ref, maps = law_affine.reference_tables(task, box, sorted(law.tables))
    rng = np.random.default_rng(5)
    feasible = 0
    for k in sorted(law.tables):
        xs = np.vstack([box.corners(), box.sample(150, rng)])
        _, opt = law_affine.best_at(ref[k], maps[k], box, xs)
        for x, best in zip(xs, opt):
            a, plan = law.decide(k, x)
            if not np.isfinite(best):
                assert a < 0
                continue
            feasible += 1
            assert a >= 0
            i = int(np.flatnonzero((law.tables[k].plans == plan).all(axis=1))[0])
            cost = law.tables[k].cost(x[None, box.plant:])[0, i]
            assert cost == pytest.approx(best, rel=1e-12)
    assert feasible > 100


def test_zonotope_test_is_exact():
    """The separating-axis test of the cells (two final rows): it says "misses" only when
    no point of the zonotope is in the window, and it finds every miss that a separating
    line exists for (checked against dense samples of random zonotopes)."""
    from pzc.codegen.law_affine import _zonotope_misses

    rng = np.random.default_rng(3)
    Z = rng.normal(size=(400, 2, 3))
    centre = rng.normal(size=(400, 2)) * 2
    lower = rng.normal(size=(400, 2)) * 2
    upper = lower + rng.uniform(0.05, 1.5, size=(400, 2))
    miss = _zonotope_misses(Z, centre, lower, upper)
    t = rng.uniform(-1, 1, size=(4000, 3))
    t[:8] = np.array(list(itertools.product((-1, 1), repeat=3)))
    pts = centre[:, None, :] + np.einsum("crd,pd->cpr", Z, t)
    hit = np.all((pts >= lower[:, None]) & (pts <= upper[:, None]), axis=2).any(axis=1)
    assert not np.any(miss & hit)
    assert miss.sum() > 100 and (~miss & ~hit).sum() < 0.05 * len(miss)


def test_case2_law_fits_max_bytes_with_fewer_cells(case2_file):
    """A law over --max-bytes with its cells is stored with fewer cells per step before
    the measured reduction is tried (pzc.codegen.law_affine.fitted)."""
    from pzc.codegen import emit_c, law_affine

    spec = pipeline.load(case2_file)
    t = spec.tasks["small"]
    task = pipeline.switched_task(spec, t)
    law = law_affine.build_affine_law(task, state_box(t, task))
    size = (lambda b: emit_c.emit_affine(b, "double", "x").table_bytes)
    one_cell = law_affine.with_cells(law, 1)
    assert size(one_cell) < size(law)
    fit = law_affine.fitted(law, size, size(one_cell))
    assert fit.exact and size(fit) <= size(one_cell)
    assert max(c.leaves for c in fit.cells.values()) < max(c.leaves for c in law.cells.values())


def test_case2_q15_is_refused(case2_file, tmp_path):
    code, out, err = run_cli("codegen", case2_file, "--task", "small", "--out", tmp_path / "o",
                             "--format", "q15")
    assert code == 2 and "--format q15 is generated for circuits with fixed levels only" in err
    assert not (tmp_path / "o").exists()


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
    boxes = dict.fromkeys(range(task.steps), box)
    _, _, lo_w, hi_w, V, E, pruned = lawmod.candidate_tails(task, boxes)
    full = lawmod.generate_tails(task, Phi, maps, lo_w, hi_w, boxes, V, E)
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


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["double", "float32"])
def test_onboard_recovery_meets_the_issue_targets(tmp_path, fmt):
    """Case 2 on board (examples/onboard_recovery.pzs): the measured figures of
    docs/performance.md."""
    gen = generate(EXAMPLES / "onboard_recovery.pzs", "reach", tmp_path / "law", fmt=fmt)
    cert, ex = gen.certificate, gen.certificate["exactness"]
    assert cert["table_bytes"] <= 16 * 1024
    assert ex["points"] >= 10_000 and ex["exact_share_feasible"] >= 0.99
    assert ex["worst_energy_gap"] is not None and ex["worst_energy_gap"] <= 0.01
    assert ex["final_box_met_share"] == 1.0
    if fmt == "float32":  # the issue's Cortex-M4 targets (docs/onboard.md)
        m4 = cert["targets"]["cortex-m4"]
        if m4.get("instructions_worst") is not None:
            assert m4["instructions_worst"] <= 1000 and m4["flash"] <= 16 * 1024 and m4["ram"] <= 1024


@pytest.mark.slow
def test_recovery_levels_law_is_proved_exact(tmp_path):
    """Case 1 with four levels (examples/recovery_micro.pzs): the cost-bound pruning keeps
    generation within budget and the law is proved exact."""
    gen = generate(EXAMPLES / "recovery_micro.pzs", "recovery", tmp_path / "law")
    cert, ex = gen.certificate, gen.certificate["exactness"]
    assert cert["pruning"]["proved_exact"] and cert["table_bytes"] <= 16 * 1024
    assert ex["exact_share"] == 1.0 and ex["final_box_met_share"] == 1.0


def test_case2_box_test_equals_the_lp(case2_file):
    """Step 3 of pzc.codegen.law_affine with two final rows (the separating axis test of
    the box's zonotope image against each window) decides as one LP per candidate does."""
    from scipy.optimize import linprog

    from pzc.codegen import law_affine

    spec = pipeline.load(case2_file)
    t = spec.tasks["small"]
    task = pipeline.switched_task(spec, t)
    box = state_box(t, task)
    ref, maps = law_affine.reference_tables(task, box, [0, 3])
    for k in (0, 3):
        tab = ref[k]
        fast = law_affine.meets_box(tab, maps[k], box)
        lp = np.zeros(len(tab), bool)
        for i in range(len(tab)):
            A = np.hstack([maps[k][:, :box.plant], tab.G[i]])
            res = linprog(np.zeros(box.size), A_ub=np.vstack([A, -A]),
                          b_ub=np.concatenate([tab.upper[i], -tab.lower[i]]),
                          bounds=list(zip(box.lo, box.hi)), method="highs")
            lp[i] = res.status == 0
        np.testing.assert_array_equal(fast, lp)
        assert 0 < lp.sum() < len(tab) or k == 3


def test_a_case2_family_refuses_a_margin(tmp_path):
    """The Case-2 law serves its family box at every step (no tube): a `margin` there is
    E-unsupported at the item, exit 2, and no output directory."""
    text = (EXAMPLES / "onboard_recovery.pzs").read_text()
    assert "us 0 .. 2 V }" in text
    spec = tmp_path / "margin.pzs"
    spec.write_text(text.replace("us 0 .. 2 V }", "us 0 .. 2 V; margin offset 0.1 V }"))
    code, out, err = run_cli("codegen", spec, "--task", "reach", "--out", tmp_path / "o")
    assert code == 2 and out == ""
    assert "error[E-unsupported]" in err and "without a tube to widen" in err
    assert f"{spec}:" in err and not (tmp_path / "o").exists()

"""`pzc codegen` of a `minimize error` task (pzc/codegen/law_error.py): the nearest-point law.

Small families (the Table 3.2 leg on on-off control, 10 steps) keep the default suite
fast: the C law's decision is compared with a brute force over every legal sequence at
many sampled states, with and without a final box; examples/onboard_error.pzs runs in
the slow test.
"""
from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest

from pzc import pipeline
from pzc.codegen import certificate, emit_error, exactness, generate, toolchain
from pzc.codegen.error_check import BruteForce, all_sequences
from pzc.codegen.family import at_state, state_box
from pzc.codegen.law_error import build_error_law, with_buckets
from tests.conftest import EXAMPLES, run_cli
from tests.test_codegen import PLANT

TASKS = """task near {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  1 ms
    final    theta 0.03 rad
    final    omega 0 rad/s
    weight   theta 3.1429e6 s^-2
    minimize error
    family   { theta -0.001 .. 0.001 rad; omega -1 .. 1 rad/s }
}
task boxed {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  1 ms
    final    theta 0.03 rad
    final    omega 0 rad/s +- 8 rad/s
    weight   theta 3.1429e6 s^-2
    minimize error
    family   { theta -0.001 .. 0.001 rad; omega -1 .. 1 rad/s }
}
task tube {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  1 ms
    final    theta 0.03 rad
    final    omega 0 rad/s
    weight   theta 3.1429e6 s^-2
    minimize error
    family   { theta -0.001 .. 0.001 rad; omega -1 .. 1 rad/s; margin offset 0.05 V }
}
task charges {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  1 ms
    final    theta 0.03 rad
    final    omega 0 rad/s
    limit    charges 1
    minimize error
    family   { theta -0.001 .. 0.001 rad; omega -1 .. 1 rad/s }
}
"""


@pytest.fixture
def unmeasured(monkeypatch):
    """No cross-compiling and emulation (tests/test_codegen.py measures the C laws)."""
    monkeypatch.setattr(toolchain, "CROSS_PREFIX", "no-such-arm-")


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("codegen_error") / "error.pzs"
    path.write_text(PLANT + TASKS)
    return path


def _task(spec_file, name):
    spec = pipeline.load(spec_file)
    t = spec.tasks[name]
    task = pipeline.switched_task(spec, t)
    return task, state_box(t, task)


def _built(law, fmt):
    files = emit_error.emit_error(law, fmt, "error.pzs")
    d = Path(tempfile.mkdtemp())
    for name, text in (("pzc_law.h", files.header), ("pzc_law.c", files.source), ("main.c", files.main)):
        (d / name).write_text(text)
    return exactness.CLaw(exactness.build_shared(d, d / "libpzc_law.so"), law, fmt)


def _brute(task, box, k, x, prev):
    """The least error over every legal sequence from (k, x) meeting the final box, by
    re-simulating each one on the remaining-horizon task (no law code involved)."""
    sub = at_state(task, box, x, k, prev)
    best = np.inf
    for seq in all_sequences(task, k, prev):
        s = sub.final_signals(seq, sub.actuators)
        if all(not r.is_box or r.lo - 1e-9 <= v <= r.hi + 1e-9 for r, v in zip(sub.actuators[0].final, s)):
            best = min(best, sub.final_error(s))
    return best


@pytest.mark.parametrize("name,cells", [("near", 64), ("boxed", 64), ("near", 1)])
def test_c_law_is_the_brute_force_argmin(spec_file, name, cells):
    """With search grids, and scanning whole tables (one cell)."""
    task, box = _task(spec_file, name)
    law = with_buckets(build_error_law(task, box, "receding", "double"), cells)
    claw = _built(law, "double")
    rng = np.random.default_rng(4)
    pts, _ = law.verification_points(60, rng)
    for k, x in pts[::3]:
        p = law.prev_mode(x)
        a, plan = claw.decide(k, x)
        opt = _brute(task, box, k, x, p)
        sub = at_state(task, box, x, k, p)
        assert np.isfinite(opt) and a == plan[0] and sub.legal(plan)
        assert sub.objective_value(plan) <= opt * (1 + 1e-9)  # gap 0 (ties allowed)
        a_py, plan_py = law.decide(k, x)
        assert sub.objective_value(plan_py) <= opt * (1 + 1e-9)


def test_brute_force_reference_agrees_with_resimulation(spec_file):
    task, box = _task(spec_file, "boxed")
    law = build_error_law(task, box, "receding", "double")
    brute = BruteForce(task, law)
    rng = np.random.default_rng(2)
    pts, _ = law.verification_points(20, rng)
    for k, x in pts[::5]:
        p = law.prev_mode(x)
        assert brute.optima(k, p, x[None])[0] == pytest.approx(_brute(task, box, k, x, p), rel=1e-9)


def test_law_stores_only_sequences_nearest_somewhere(spec_file):
    """Every stored sequence is the optimum at some point of a dense grid of z (the cell
    test keeps no sequence whose cell misses the box, up to cells thinner than the grid)."""
    task, box = _task(spec_file, "near")
    law = build_error_law(task, box, "receding", "double")
    t = law.tables[(0, 0)]
    b = law.tube[0][0]
    axes = [np.linspace(b.lo[r], b.hi[r], 400) for r in range(2)]
    z = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
    hit = set(np.argmin(t.errors(z, law.weights), axis=1).tolist())
    assert len(hit) >= 0.9 * len(t) and len(t) <= 2 ** task.steps


@pytest.mark.parametrize("fmt,kind", [("double", "receding"), ("float32", "receding"), ("double", "open-loop")])
def test_generate_checks_the_error_law(spec_file, tmp_path, fmt, kind, unmeasured):
    out = tmp_path / "law"
    gen = generate(spec_file, "near", out, law=kind, fmt=fmt, points=600)
    cert = json.loads((out / "certificate.json").read_text())
    ex = cert["exactness"]
    assert cert["law"] == kind and cert["pruning"]["proved_exact"]
    assert ex["exact_share"] == 1.0 and ex["worst_energy_gap"] == 0.0 and ex["final_box_met_share"] == 1.0
    assert ex["cross_checked_with_enumerate"]["agreed"] == ex["cross_checked_with_enumerate"]["points"] > 0
    assert gen.ok and "proved exact" in gen.text()
    c = (out / "pzc_law.c").read_text()
    assert "malloc(" not in c and "#include <math.h>" not in c


def test_error_law_over_its_tube(spec_file, tmp_path, unmeasured):
    gen = generate(spec_file, "tube", tmp_path / "law", points=600)
    cert = gen.certificate
    assert len(cert["tube"]) == 10 and cert["exactness"]["exact_share"] == 1.0


def test_error_law_with_a_box_respects_it(spec_file, tmp_path, unmeasured):
    gen = generate(spec_file, "boxed", tmp_path / "law", points=600)
    ex = gen.certificate["exactness"]
    assert ex["exact_share"] == 1.0 and ex["final_box_met_share"] == 1.0
    assert "PZC_BOXED     1" in (tmp_path / "law" / "pzc_law.h").read_text()


def test_q15_error_law_is_refused(spec_file, tmp_path):
    code, _, err = run_cli("codegen", spec_file, "--task", "near", "--out", tmp_path / "o", "--format", "q15")
    assert code == 2 and "error[E-argument]" in err and "double or float32, not q15" in err
    assert not (tmp_path / "o").exists()


def test_error_law_with_charge_limit_is_refused(spec_file, tmp_path):
    code, _, err = run_cli("codegen", spec_file, "--task", "charges", "--out", tmp_path / "o")
    assert code == 2 and "error[E-unsupported]" in err and "limits the chargings" in err
    assert not (tmp_path / "o").exists()


def test_error_law_over_max_bytes_is_refused_with_its_size(spec_file, tmp_path):
    code, _, err = run_cli("codegen", spec_file, "--task", "near", "--out", tmp_path / "o", "--max-bytes", "64")
    assert code == 2 and "error[E-law-size]" in err and "over --max-bytes 64" in err
    assert not (tmp_path / "o").exists()
    # the help names only what can shrink this law: float32 is its one smaller format (no q15)
    assert "help: narrow the `family` box, use --format float32, --law open-loop, or raise --max-bytes" in err


@pytest.mark.skipif(toolchain.cross_missing_reason() is not None, reason=toolchain.cross_missing_reason() or "")
def test_error_law_is_measured_on_both_targets(spec_file, tmp_path, monkeypatch):
    monkeypatch.setattr(certificate, "EMULATION_BUDGET", 100_000)  # a prefix of the points
    gen = generate(spec_file, "near", tmp_path / "law", fmt="float32", points=300)
    for name in ("cortex-m0plus", "cortex-m4"):
        fig = gen.certificate["targets"][name]
        assert fig["flash"] > 0 and fig["host_mismatches"] in (0, None)


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["double", "float32"])
def test_onboard_error_example(tmp_path, fmt):
    gen = generate(EXAMPLES / "onboard_error.pzs", "near", tmp_path / "law", fmt=fmt)
    ex = gen.certificate["exactness"]
    assert ex["points"] >= 10_000 and ex["exact_share"] == 1.0 and ex["worst_energy_gap"] == 0.0
    assert gen.certificate["table_bytes"] <= 16 * 1024


def test_a_box_with_more_candidates_than_cell_tests_is_refused_at_once(spec_file, tmp_path, monkeypatch):
    """Each candidate of a box costs one LP cell test: beyond MAX_CELL_TESTS the generation
    is refused (E-refused, exit 1, no directory) by a count, not left to run for hours (a
    family box of +-0.5 rad keeps all 2^20 sequences of onboard_error)."""
    from pzc.codegen import law_error

    monkeypatch.setattr(law_error, "MAX_CELL_TESTS", 3)
    code, _, err = run_cli("codegen", spec_file, "--task", "near", "--out", tmp_path / "o")
    assert code == 1 and "error[E-refused]" in err and "(limit 3)" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()

"""`pzc codegen` of a sensing task: the chapter-IV update law (pzc.codegen.update_law).

The default tests use examples/sensing.pzs's plant with a 2,000-sample Monte Carlo and a
small check; the slow ones generate the example's own tasks (20,000 samples, 10,000
points) and measure them on the targets.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pzc import pipeline
from pzc.analysis.sensing.schedule_task import schedule
from pzc.codegen import certificate, generate, toolchain
from pzc.codegen.update_check import check_points, every_error
from pzc.analysis.sensing.cases import section_4_4
from pzc.codegen.update_law import (SEQUENCE_LIMIT, build_update_law, cell_distances, choose,
                                    line_cells, scores)
from tests.conftest import EXAMPLES, run_cli

SOURCE = (EXAMPLES / "sensing.pzs").read_text()
PLANT = SOURCE[:SOURCE.index("# 4.4.2.1")]
TASK = """task {name} {{
    actuator leg
    circuit  {circuit}
    steps    {steps}
    start    theta 0 rad +- 0.01 rad, omega 0 rad/s +- 10 rad/s
    final    theta 0.1 rad
    final    omega 0 rad/s
    weight   theta 5.3141e4 s^-2
    minimize error
    disturbance noise input 3.1623 V
    disturbance seed 1
    sensor   theta 0.01 rad
    {extra}
    montecarlo {samples}
}}
"""
THREE = """circuit three {
    supply 20 V
    level off  0 V
    level half 10 V
    level on   20 V
    off -> half charge
    half -> on charge
    on -> half drain
    half -> off drain
}
"""
SPEC = PLANT + THREE + "".join(TASK.format(name=n, circuit=c, extra=e, samples=s, steps=k)
                               for n, c, e, s, k in (
    ("single", "onoff", "", 2000, 25), ("tiny", "onoff", "", 100, 12),
    ("none", "onoff", "updates 0", 200, 25), ("levels", "three", "", 200, 25)))


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("sensing") / "sensing_small.pzs"
    path.write_text(SPEC)
    return path


@pytest.fixture(scope="module")
def single(spec_file, tmp_path_factory):
    """The float32 law of `single`, measured on a prefix of the points (a small budget)."""
    out = tmp_path_factory.mktemp("law") / "law"
    budget = certificate.EMULATION_BUDGET
    certificate.EMULATION_BUDGET = 200_000
    try:
        gen = generate(spec_file, "single", out, fmt="float32", points=600)
    finally:
        certificate.EMULATION_BUDGET = budget
    return gen, out


@pytest.fixture(scope="module")
def python_law(spec_file):
    """`pzc schedule`'s result for `single` and the law built from it, in Python."""
    spec = pipeline.load(spec_file)
    found, _ = schedule(spec, "single")
    return found, build_update_law(found, pipeline.pick_task(spec, "single"), found.level_task)


def test_the_law_in_the_monte_carlo_matches_pzc_schedule(single, python_law):
    gen, out = single
    cert = json.loads((out / "certificate.json").read_text())
    mc = cert["monte_carlo"]
    found, _ = python_law
    assert mc["samples"] == 2000 and mc["update_times"] == [16]
    assert mc["exact_mean"] == pytest.approx(found.monte_carlo.mean, rel=1e-12)  # pzc schedule's own
    assert abs(mc["law_mean"] - mc["exact_mean"]) <= mc["exact_standard_error"]
    assert mc["within_one_standard_error"] and gen.ok
    assert cert["sequences"] <= SEQUENCE_LIMIT
    assert sorted(p.name for p in out.iterdir()) == ["certificate.json", "main.c", "pzc_law.c", "pzc_law.h"]
    source = (out / "pzc_law.c").read_text()
    assert "malloc(" not in source and "#include <math.h>" not in source
    assert "static const float pzc_offset[64]" in source


def test_the_c_law_is_the_exact_decision_on_the_check_points(single):
    gen, out = single
    ex = gen.certificate["exactness"]
    region = ex["proved_region"]
    assert ex["points"] >= 600 and region["points"] > 300
    assert region["exact"] == region["points"]  # the proved ellipsoid: every point exact
    assert ex["resolver_agrees_with_enumeration"]["agreed"] == ex["points"]
    [update] = gen.certificate["updates"]
    assert update["step"] == 16 and update["candidates"] == 512 and update["stored"] == 64
    assert update["radius_sd"] > 4  # 64 of the 80 cells within 6 sd hold all but 1e-5 of it
    assert update["probability_optimum_stored"]["exact"] > 0.99999


def test_the_host_build_is_the_python_law(single, python_law):
    gen, out = single
    _, law = python_law
    steps, states, _, _ = check_points(law, 300, np.random.default_rng(5))
    host = toolchain.HostLaw(out)
    try:
        for k, x in zip(steps, states):
            action, plan = host.decide(int(k), x)
            assert plan == law.decide(int(k), x).tolist() and action == plan[0]
        # before the update the step-1 sequence, after it the chosen remainder
        assert host.decide(3, states[0])[1] == law.nominal[3:].tolist()
        chosen = host.decide(16, states[0])[1]
        assert host.decide(20, states[0])[1] == chosen[4:]
    finally:
        host.close()


def test_stored_cells_cover_the_proved_segment(python_law):
    """Brute force along the segment of the estimate: each point's optimum over all 512
    sequences has the point in its cell interval, and inside the proved radius it is stored."""
    found, law = python_law
    t = law.tables[0]
    offset, slope, bits = scores(found.plant, 9, t.centre)
    lo, hi = line_cells((slope @ t.axes)[:, 0], offset)
    ts = np.linspace(-6, 6, 6001)
    errors = every_error(found.plant, 9, t.centre + np.outer(ts, t.axes[:, 0]))
    best = np.argmin(errors, axis=1)
    assert np.all((lo[best] <= ts + 1e-9) & (ts - 1e-9 <= hi[best]))  # the cells are the argmin's
    stored = {tuple(p) for p in law.bits(t.plans)}
    inside = np.abs(ts) < t.radius
    assert all(tuple(bits[b]) in stored for b in best[inside])


def test_the_summary_names_the_figures(single):
    gen, out = single
    text = gen.text()
    assert f"update law of task 'single' (thesis chapter IV, float32) in {out}: 64 sequences" in text
    assert "step 16: 64 of 512, for every estimate within 4.3" in text
    mc = gen.certificate["monte_carlo"]
    assert f"law {mc['law_mean']:.6g} ± {mc['law_standard_error']:.3g}, exact {mc['exact_mean']:.6g}" in text
    assert "(within one standard error)" in text


@settings(max_examples=5, deadline=None)
@given(st.floats(0.2, 3.0), st.floats(-1.0, 1.0), st.integers(4, 40), st.integers(0, 2 ** 16))
def test_stored_cells_cover_the_proved_disc(scale, skew, budget, seed):
    """Brute force on a two-dimensional estimate (the LP path): for any axes and budget,
    the optimum over all 64 remainders of every point inside the proved radius is stored,
    and no point lies closer to the mean than its optimum's cell distance."""
    plant = section_4_4()
    rng = np.random.default_rng(seed)
    centre = np.array([0.14, -10.0])
    axes = np.array([[0.01 * scale, 0.002 * skew], [2.0 * skew, 3.0 * scale]])
    offset, slope, _ = scores(plant, 6, centre)
    kappa = cell_distances(offset, slope, axes)
    keep, radius = choose(kappa, rng.uniform(size=64), budget)
    assert len(keep) <= budget
    ts = rng.standard_normal((4000, 2)) * 3
    best = np.argmin(every_error(plant, 6, centre + ts @ axes.T), axis=1)
    norm = np.linalg.norm(ts, axis=1)
    assert np.all(kappa[best] <= norm + 1e-9)
    assert set(best[norm < radius]) <= set(keep.tolist())


def test_tables_over_max_bytes_leave_no_directory(spec_file, tmp_path):
    code, out, err = run_cli("codegen", spec_file, "--task", "tiny", "--out", tmp_path / "o",
                             "--max-bytes", "100")
    assert code == 2 and out == ""
    assert "error[E-law-size]" in err and "over --max-bytes 100" in err
    assert list(tmp_path.iterdir()) == []


def test_a_sensing_task_without_an_update_is_refused_at_its_sensor_line(spec_file, tmp_path):
    code, out, err = run_cli("codegen", spec_file, "--task", "none", "--out", tmp_path / "o")
    line = SPEC[:SPEC.index("    sensor", SPEC.index("task none"))].count("\n") + 1
    assert code == 2 and out == ""
    assert f"{spec_file}:{line}:5: error[E-unsupported]: task 'none' has no update" in err
    assert "Traceback" not in err and list(tmp_path.iterdir()) == []


def test_a_sensing_task_on_three_levels_is_refused_with_a_position(spec_file, tmp_path):
    code, out, err = run_cli("codegen", spec_file, "--task", "levels", "--out", tmp_path / "o")
    assert code == 2 and "error[E-unsupported]" in err and "exactly two levels" in err
    assert f"{spec_file}:" in err and "Traceback" not in err and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("option", [("--format", "q15"), ("--law", "open-loop")])
def test_formats_and_laws_the_update_law_lacks_are_usage_errors(spec_file, tmp_path, option):
    code, out, err = run_cli("codegen", spec_file, "--task", "single", "--out", tmp_path / "o", *option)
    assert code == 2 and "error[E-argument]" in err and option[1] in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("task, fmt", [("single", "double"), ("two", "float32"), ("high_two_updates", "double")])
def test_sensing_examples_meet_the_chapter_iv_target(tmp_path, task, fmt):
    gen = generate(EXAMPLES / "sensing.pzs", task, tmp_path / "law", fmt=fmt)
    cert = gen.certificate
    mc, ex = cert["monte_carlo"], cert["exactness"]
    assert mc["samples"] == 20_000 and ex["points"] >= 10_000
    assert cert["sequences"] <= SEQUENCE_LIMIT
    assert abs(mc["law_mean"] - mc["exact_mean"]) <= mc["exact_standard_error"]
    assert ex["proved_region"]["exact"] == ex["proved_region"]["points"]
    for name, fig in cert["targets"].items():
        if fig.get("instructions_worst") is not None:
            assert fig["host_mismatches"] == 0, name

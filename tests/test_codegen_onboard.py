"""A generated law measured and run in the loop (docs/onboard.md): `pzc codegen`'s C for a
small family (the Table 3.2 leg on on-off control, 8 steps, a box at the first decision
and a margin of 0.5 V of input offset that widens the tube of the later ones) built for the host,
cross-compiled and emulated on both targets with every emulated decision equal to the
host build's, its certificate completed with the measured figures, and `pzc simulate
--law` deciding the receding loop as the exact re-solver does."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import run_cli
from test_codegen import PLANT, tube_scale
from pzc.codegen import certificate, emulate, generate, toolchain

CROSS_MISSING = toolchain.cross_missing_reason() or emulate.missing_reason()
needs_emulator = pytest.mark.skipif(CROSS_MISSING is not None, reason=CROSS_MISSING or "")

SPEC = PLANT + """task small {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  0.8 ms
    final    theta 0.02 rad +- 0.002 rad
    final    omega 0 rad/s +- 20 rad/s
    minimize energy
    energy   quadratic
    family   { theta -0.002 .. 0.002 rad; omega -2 .. 2 rad/s; margin offset 0.5 V }
}
"""


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("onboard") / "small.pzs"
    path.write_text(SPEC)
    return path


STEPS = 8


@pytest.fixture(scope="module")
def laws(spec_file, tmp_path_factory):
    """format -> the generated law (made on first use)."""
    made = {}

    def law(fmt: str):
        if fmt not in made:
            out = tmp_path_factory.mktemp(f"law-{fmt}") / "law"
            made[fmt] = generate(spec_file, "small", out, fmt=fmt, points=1000)
        return made[fmt]

    return law


@pytest.fixture(scope="module")
def generated(laws):
    return laws("double")


def box_points(cert: dict, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """n (k, x) points over the certificate's box, every step, the level read from u."""
    rng = np.random.default_rng(seed)
    lo, hi = (np.array([cert["box"][s][i] for s in cert["state"]]) for i in (0, 1))
    steps = rng.integers(0, STEPS, n)
    states = rng.uniform(lo, hi, (n, len(lo)))
    states[:, -1] = rng.choice([lo[-1], hi[-1]], n)  # the actuator voltage at a level
    return steps, states


@needs_emulator
@pytest.mark.parametrize("fmt", ("float32", pytest.param("double", marks=pytest.mark.slow)))
def test_generated_law_measured_on_both_targets(laws, fmt):
    law_dir, cert = laws(fmt).out_dir, laws(fmt).certificate
    n = 60
    steps, states = box_points(cert, n)
    done = []
    full = certificate.complete(law_dir, cert, steps, states, progress=done.append)
    assert sum(done) == 2 * n
    assert full["exactness"] == cert["exactness"] and full["sequences"] == cert["sequences"]
    for name, fig in full["targets"].items():
        assert fig["host_mismatches"] == 0 and fig["points"] == n
        assert fig["flash"] >= fig["object"]["text"] >= cert["table_bytes"]
        assert fig["data"] == fig["bss"] == 0  # const tables, no state: RAM is the stack
        assert fig["instructions_worst"] >= fig["instructions_mean"] > 10
        assert 0 < fig["stack_bytes_worst"] <= fig["ram"] < 1024
    # the M4F (FPU, Thumb-2) needs fewer instructions than the soft-float M0+
    m0, m4 = full["targets"]["cortex-m0plus"], full["targets"]["cortex-m4"]
    assert m4["instructions_worst"] < m0["instructions_worst"]
    path = certificate.write(law_dir, full)
    assert json.loads(path.read_text())["measured_with"]["unicorn"] == "2.1.4"


def test_generated_law_in_the_loop(generated, spec_file):
    code, out, err = run_cli("simulate", str(spec_file), "--task", "small",
                             "--law", str(generated.out_dir))
    assert "Traceback" not in err and code == 0, out + err
    assert f"(the C law of {generated.out_dir})" in out
    assert "(the same sequence)" in out
    assert f"the law decided as the exact re-solver at {STEPS} of {STEPS} steps" in out


@pytest.mark.parametrize("offset", ("0.2V", "-0.2V", "0.5V", "-0.5V"))
def test_generated_law_loop_json_under_an_offset(generated, spec_file, offset):
    """Within the family's margin (0.5 V) the disturbed loop stays in the law's tube while a
    feasible sequence exists, and the law decides as the exact re-solver there."""
    code, out, _ = run_cli("simulate", str(spec_file), "--task", "small", "--json",
                           f"--offset={offset}", "--law", str(generated.out_dir))
    d = json.loads(out)
    assert d["disagreements"] == [] and len(d["steps"]) == STEPS
    first_fallback = min(d["no_feasible"], default=STEPS)
    assert all(k > first_fallback for k in d["outside_box"])
    if offset in ("0.2V", "-0.2V"):  # the final box stays in reach: every step agrees
        assert d["outside_box"] == [] and d["no_feasible"] == [] and d["same_sequence"]
    # where they differ, both loops fell back (the box out of reach): the law's fallback
    # (its least violating candidate) and the Python loop's (lexicographic minimum
    # final error) may then choose otherwise; the steps before agree
    differ = [s["step"] for s in d["steps"] if s["law"] != s["exact"]]
    assert all(s["law"] is None and s["exact_status"] == "fallback"
               for s in d["steps"] if s["step"] in differ)
    assert d["no_feasible"] == differ or d["same_sequence"]
    # the exit code says whether the law's loop ends in the box (here as the exact loop's)
    assert code == (0 if d["exact_closed"]["ok"] else 1) and d["ok"] == d["exact_closed"]["ok"]


def test_a_q15_law_runs_in_the_loop(laws, spec_file):
    """certificate.json carries the box's scales (pzc_state_scale is int16, holds 1s), so
    `pzc simulate --law` encodes the measured state and the q15 law decides the loop."""
    gen = laws("q15")
    scale = gen.certificate["state_scale"]
    assert scale == pytest.approx(tube_scale(gen.certificate), rel=1e-12)
    code, out, err = run_cli("simulate", str(spec_file), "--task", "small", "--json",
                             "--law", str(gen.out_dir))
    assert "Traceback" not in err and code == 0, out + err
    d = json.loads(out)
    assert d["same_sequence"] and d["disagreements"] == [] and d["outside_box"] == []
    assert len(d["steps"]) == STEPS and d["ok"]


@pytest.fixture(scope="module")
def micro_law(tmp_path_factory):
    from conftest import EXAMPLES

    out = tmp_path_factory.mktemp("micro") / "law"
    generate(EXAMPLES / "onboard_micro.pzs", "reach", out, fmt="float32", points=2000)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("disturbance", (["--offset=0.03V"], ["--offset=-0.03V"],
                                         ["--noise", "1e-6rad,0.005rad/s", "--seed", "3"]))
def test_onboard_micro_law_holds_the_disturbed_loop(micro_law, disturbance):
    """examples/onboard_micro.pzs (margin offset 0.03 V): under disturbances within the
    margin the float32 law's closed loop stays in its tube at all 20 steps and decides as
    the exact re-solver at every one (docs/onboard.md)."""
    from conftest import EXAMPLES

    out = micro_law
    code, text, _ = run_cli("simulate", str(EXAMPLES / "onboard_micro.pzs"), "--task", "reach", "--json",
                            *disturbance, "--law", str(out))
    d = json.loads(text)
    assert code == 0 and d["ok"] and d["same_sequence"]
    assert d["outside_box"] == [] and d["no_feasible"] == [] and d["disagreements"] == []
    assert all(s["law"] == s["exact"] for s in d["steps"]) and len(d["steps"]) == 20

"""The q15 law's integer arithmetic (pzc.codegen.q15) against exact rationals, the
compiled C against that arithmetic, and the q15 laws' exactness (issue 14: the final box
met on every feasible point)."""
from __future__ import annotations

import ctypes
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pzc import pipeline
from pzc.codegen import emit_c, exactness, generate
from pzc.codegen import q15 as fixed
from pzc.codegen.family import state_box
from pzc.codegen.law import build_law
from tests.conftest import EXAMPLES
from tests.test_codegen import SPEC

coefficient = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False).filter(lambda v: v == 0 or abs(v) > 1e-9)
scale = st.floats(min_value=1e-6, max_value=1e3)
int16 = st.integers(min_value=-32768, max_value=32767)


@st.composite
def rows(draw):
    """(format, M row, scales, x, window offsets in units of the row's step u): the row at
    a factor up to its largest (a smaller one when another row of the step limits K)."""
    plant = draw(st.integers(min_value=1, max_value=3))
    m = draw(st.lists(coefficient, min_size=plant, max_size=plant))
    s = draw(st.lists(scale, min_size=plant, max_size=plant))
    x = draw(st.lists(int16, min_size=plant, max_size=plant))
    share = Fraction(draw(st.floats(min_value=1e-6, max_value=1.0)))
    largest = fixed.largest_factor(m, s) or Fraction(1 << 20)
    fmt = fixed.row_format(m, s, largest * share)
    below = draw(st.floats(min_value=-8, max_value=8))
    above = draw(st.floats(min_value=-8, max_value=8))
    return fmt, m, s, x, below, above


def exact_z(m, s, x) -> Fraction:
    return sum(Fraction(float(a)) * Fraction(float(b)) * int(v) for a, b, v in zip(m, s, x)) / fixed.ONE


@settings(max_examples=400, deadline=None)
@given(rows())
def test_the_integer_window_is_inside_the_window_and_misses_only_its_edge(row):
    """L <= z_C <= U implies lo <= z <= hi exactly (z = M x_phys at the int16 state, in
    rationals), and every z at least (P/2 + 1) u inside both ends passes; the windows are
    drawn a few units u from z, where the rounding decides."""
    fmt, m, s, x, below, above = row
    plant = len(m)
    z = exact_z(m, s, x)
    u = Fraction(fmt.unit)
    lo, hi = float(z - Fraction(below) * u), float(z + Fraction(above) * u)
    L, U = fixed.window(lo, hi, fmt, plant)
    zc = fixed.z_c(fmt, x)
    assert abs(zc) <= 2 ** 30 + 1
    if L <= zc <= U:
        assert Fraction(lo) <= z <= Fraction(hi)
    sure = Fraction(fixed.sure_margin(fmt, plant))
    if Fraction(lo) + sure <= z <= Fraction(hi) - sure:
        assert L <= zc <= U


@settings(max_examples=300, deadline=None)
@given(rows())
def test_the_row_format_fits_int32_and_z_c_is_the_floor(row):
    """sum |c_i| <= 2^31 - 1 (c_i within 1/2 of a_i F); the halves rebuild c_i (int16
    high, uint16 low); z_C is floor(sum c_i x_i / 2^16), within P/4 + 1 of F z / 2^16."""
    fmt, m, s, x, _, _ = row
    c = fmt.coefficients
    assert sum(abs(v) for v in c) <= fixed.INT32_MAX
    a = [Fraction(float(p)) * Fraction(float(q)) / fixed.ONE for p, q in zip(m, s)]
    assert all(abs(ci - ai * fmt.factor) <= Fraction(1, 2) for ci, ai in zip(c, a))
    assert all(-32768 <= h <= 32767 for h in fmt.high) and all(0 <= v <= 65535 for v in fmt.low)
    assert [h * 65536 + v for h, v in zip(fmt.high, fmt.low)] == list(c)
    total = sum(ci * int(v) for ci, v in zip(c, x))
    assert fixed.z_c(fmt, x) == total // 65536
    z = exact_z(m, s, x)
    assert abs(fixed.z_c(fmt, x) - z * fmt.factor / 65536) <= Fraction(len(m), 4) + 1


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(coefficient, coefficient), min_size=1, max_size=3),
       st.lists(scale, min_size=2, max_size=2), st.lists(scale, min_size=3, max_size=3))
def test_a_step_of_z_c_is_one_share_of_every_rows_tolerance(matrix, s, tolerance):
    """step_formats: every row fits int32, u_r / tol_r is one K for the step, and the row
    that limits K is at its largest factor."""
    M = np.array(matrix)
    tol = tolerance[:len(matrix)]
    fmts = fixed.step_formats(M, s, tol)
    assert all(sum(abs(c) for c in f.coefficients) <= fixed.INT32_MAX for f in fmts)
    K = {Fraction(float(t)) * f.factor / 65536 for f, t in zip(fmts, tol)}
    assert len(K) == 1
    largest = [fixed.largest_factor(row, s) for row in M]
    assert all(g is None or f.factor <= g for f, g in zip(fmts, largest))
    if any(g is not None for g in largest):
        assert any(g is not None and f.factor == g for f, g in zip(fmts, largest))


@pytest.fixture(scope="module")
def small_law(tmp_path_factory):
    path = tmp_path_factory.mktemp("q15") / "small.pzs"
    path.write_text(SPEC)
    spec = pipeline.load(path)
    t = spec.tasks["small"]
    task = pipeline.switched_task(spec, t)
    return build_law(task, state_box(t, task), "receding", "q15"), path


def python_decision(law, k: int, q: np.ndarray) -> int:
    """The first candidate of table (k, previous level) whose integer windows hold z_C,
    in pzc.codegen.q15's integers: the law's first action, -1 for none."""
    P = law.box.plant
    scales = emit_c.q15_state_scale(law.box.lo, law.box.hi)
    formats = fixed.step_formats(law.M[k][:, :P], scales[:P], law.tolerance)
    t = law.tables.get((k, law.prev_mode(fixed.decode(q, scales))))
    if t is None:
        return -1
    zc = [fixed.z_c(f, q[:P]) for f in formats]
    for i in range(len(t)):
        if all(L <= z <= U for z, (L, U) in
               zip(zc, (fixed.window(t.lower[i, r], t.upper[i, r], f, P) for r, f in enumerate(formats)))):
            return int(t.plans[i, 0])
    return -1


def test_the_compiled_c_computes_the_proved_integers(small_law, tmp_path):
    """At int16 states a few LSBs around the windows' corners (where the rounding
    decides) and at random ones, the compiled law's action is the first candidate whose
    integer windows hold z_C as pzc.codegen.q15 computes it."""
    law, _ = small_law
    files = emit_c.emit(law, "q15", "small.pzs")
    for name, text in (("pzc_law.h", files.header), ("pzc_law.c", files.source), ("main.c", files.main)):
        (tmp_path / name).write_text(text)
    lib = ctypes.CDLL(str(exactness.build_shared(tmp_path, tmp_path / "libq.so")))
    scales = emit_c.q15_state_scale(law.box.lo, law.box.hi)
    P = law.box.plant
    rng = np.random.default_rng(3)
    checked = disagree = 0
    for (k, p), t in sorted(law.tables.items()):
        Mp = law.M[k][:, :P]
        for i in range(len(t)):
            corner = np.array([t.lower[i, 0], t.upper[i, 1]])
            x = np.linalg.solve(Mp, corner) if abs(np.linalg.det(Mp)) > 0 else np.zeros(P)
            q0 = fixed.encode(np.concatenate([x, [law.voltages[p]]]), scales)
            for d in rng.integers(-6, 7, (40, P)):
                q = q0.copy()
                q[:P] = np.clip(q[:P] + d, -32768, 32767)
                plan = (ctypes.c_int8 * law.steps)()
                got = lib.pzc_law_decide(k, (ctypes.c_int16 * len(q))(*q.tolist()), plan)
                disagree += int(got != python_decision(law, k, q))
                checked += 1
    assert checked >= 100 and disagree == 0


def test_a_small_q15_law_meets_the_final_box_on_every_feasible_point(small_law, tmp_path):
    """The receding q15 law of the small family: exact at every checked int16 state,
    the final box met on all the feasible ones."""
    _, path = small_law
    gen = generate(path, "small", tmp_path / "law", fmt="q15", points=2000)
    ex = gen.certificate["exactness"]
    assert ex["points"] >= 2000 and ex["infeasible_points"] < ex["points"]
    assert ex["final_box_met_share"] == 1.0 and ex["exact_share"] == 1.0
    assert ex["worst_energy_gap"] == 0.0 and gen.ok


@pytest.mark.slow
def test_onboard_micro_q15_meets_the_final_box_on_every_feasible_point(tmp_path):
    """examples/onboard_micro.pzs at --format q15 over its tube, 10,000 points: the
    final box met on 100 % of the feasible points (was 97.99 % with int16 coefficients
    and the input's rounding in the windows), exact on >= 99 %, no energy gap; where the
    cross toolchain is installed, the Cortex-M4 targets of the issue."""
    gen = generate(EXAMPLES / "onboard_micro.pzs", "reach", tmp_path / "law", fmt="q15")
    ex = gen.certificate["exactness"]
    assert ex["points"] >= 10_000
    assert ex["final_box_met_share"] == 1.0
    assert ex["exact_share_feasible"] >= 0.99 and ex["worst_energy_gap"] is not None
    assert ex["worst_energy_gap"] <= 0.01
    assert math.isfinite(ex["worst_energy_gap"])
    m4 = gen.certificate["targets"]["cortex-m4"]
    if m4.get("instructions_worst") is not None:  # the Cortex-M4 targets
        assert m4["instructions_worst"] <= 1000 and m4["flash"] <= 16 * 1024 and m4["ram"] <= 1024
        assert m4["host_mismatches"] == 0


def test_the_tube_holds_the_int16_readings_of_the_family_box(small_law):
    """read_as_given: the reading of every corner of the family box (and of random states
    in it) lies in a box of step 0's tube after its level, so the law is exact there."""
    law, path = small_law
    spec = pipeline.load(path)
    t = spec.tasks["small"]
    box = state_box(t, pipeline.switched_task(spec, t))
    scales = emit_c.q15_state_scale(law.box.lo, law.box.hi)
    P = box.plant
    rng = np.random.default_rng(5)
    xs = np.vstack([box.corners(), box.sample(200, rng)])
    for p, v in enumerate(law.voltages):
        xs[:, P] = v
        read = fixed.decode(fixed.encode(xs, scales), scales)
        z = read @ law.M[0].T
        inside = np.zeros(len(z), bool)
        for b in (b for b in law.tube[0] if b.prev == p):
            inside |= np.all((z >= b.lo) & (z <= b.hi), axis=1)
        assert inside.all()


def test_the_check_points_are_int16_states_inside_the_tube(small_law):
    """on_grid: each point is an int16 state (encoding it again changes nothing) whose
    free final response lies in a box of its step after its level."""
    law, _ = small_law
    scales = emit_c.q15_state_scale(law.box.lo, law.box.hi)
    pts = law.verification_points(300, np.random.default_rng(2))[0]
    grid, kept = fixed.on_grid(law, pts, scales)
    assert len(grid) == len(kept) == len(pts)
    for (k, x), i in zip(grid, kept):
        assert pts[i][0] == k
        assert np.array_equal(fixed.decode(fixed.encode(x, scales), scales), x)
        z = law.M[k] @ x
        assert any(np.all((z >= b.lo) & (z <= b.hi)) for b in law.tube[k] if b.prev == law.prev_mode(x))


def test_simulate_asks_the_exact_resolver_at_the_state_a_q15_law_reads(tmp_path):
    """HostLaw.given_state: a q15 law's decoded int16 state; any other law's state itself."""
    from pzc.codegen import toolchain
    from tests import codegen_fixture as fx

    q = toolchain.HostLaw(fx.write_law(tmp_path / "q", "q15"))
    d = toolchain.HostLaw(fx.write_law(tmp_path / "d", "double"))
    try:
        x = [0.123456789, -0.987654321]
        assert q.given_state(x) == [round(0.123456789 * 32768) / 32768, round(-0.987654321 * 16384) * 2 / 32768]
        assert d.given_state(x) == x
    finally:
        q.close()
        d.close()

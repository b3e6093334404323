"""`limit charges K` in the on-board laws (issue 14, pzc/codegen/charges.py): the closings
still allowed are an entry of the law's state x (``charges.left``; on a circuit with
modes also ``charges.closed``), and the compiled C law decides as brute force over every
legal sequence within them, on a level task and on a Case-2 task.
"""
from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from pzc import pipeline
from pzc.codegen import generate, toolchain
from pzc.codegen.family import at_state, state_box
from pzc.codegen.law import build_law, edge_costs
from tests.conftest import run_cli
from tests.test_codegen import PLANT, SPEC2, _brute_force

LEVEL = PLANT + """task small {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  1.2 ms
    final    theta 0.05 rad +- 0.002 rad
    final    omega 0 rad/s +- 20 rad/s
    minimize energy
    energy   quadratic
    limit    charges 2
    family   { theta -0.001 .. 0.001 rad; omega -1 .. 1 rad/s; margin offset 0 V }
}
"""
CASE2 = SPEC2.replace("ENERGY", "drawn").replace("    family", "    limit    charges 1\n    family", 1)


def closings(sub, seqs: np.ndarray) -> np.ndarray:
    """The closings of the supply switch of each sequence (rows) of ``sub`` (eq 3.21)."""
    CH = np.zeros((len(sub.modes),) * 2, int)
    for a, b, d in sub.edges():
        CH[a, b] = d["charges"]
    prev = np.full(len(seqs), sub.mode_index(sub.initial_mode))
    out = np.zeros(len(seqs), int)
    for i in range(seqs.shape[1]):
        out += CH[prev, seqs[:, i]]
        prev = seqs[:, i]
    return out


def brute_level(sub):
    """(cost, feasible, sequences) of every level sequence of ``sub``: the final signals
    (eq 2.7), the edge objectives, the acceptance tolerance of 1e-9 and the charge limit."""
    ld, n = sub.actuators[0], sub.steps
    seqs = np.array(list(itertools.product(range(len(sub.modes)), repeat=n)))
    V = np.array([m.b[0] for m in sub.modes])
    rows = [r.signal for r in ld.final]
    s = sub.free_response(ld)[rows][None, :] + V[seqs] @ sub.input_map(ld)[rows].T
    E = edge_costs(sub)
    prev = np.full(len(seqs), sub.mode_index(sub.initial_mode))
    cost = np.zeros(len(seqs))
    for i in range(n):
        cost += E[prev, seqs[:, i]]
        prev = seqs[:, i]
    lo = np.array([r.lo for r in ld.final]) - 1e-9
    hi = np.array([r.hi for r in ld.final]) + 1e-9
    ok = np.all((lo <= s) & (s <= hi), axis=1) & np.isfinite(cost) & (closings(sub, seqs) <= sub.charge_limit)
    return cost, ok, seqs


def assert_decides_as_brute_force(law, sub, brute, k: int, x) -> bool:
    """The C law's decision at (k, x) against brute force on ``sub``; True if feasible."""
    cost, ok, _ = brute(sub)
    a, plan = law.decide(k, x)
    if not ok.any():
        assert a < 0, (k, x)
        return False
    assert a >= 0, (k, x)
    assert sub.legal(plan) and sub.sequence_cost(plan)["charges"] <= sub.charge_limit
    assert sub.objective_value(plan) == pytest.approx(cost[ok].min(), rel=1e-9)
    return True


def _load(path, name="small"):
    spec = pipeline.load(path)
    t = spec.tasks[name]
    task = pipeline.switched_task(spec, t)
    return task, state_box(t, task)


@pytest.fixture(scope="module")
def level(tmp_path_factory):
    """The level task's spec file, its generated law directory and certificate."""
    d = tmp_path_factory.mktemp("charges")
    (d / "level.pzs").write_text(LEVEL)
    gen = generate(d / "level.pzs", "small", d / "law", points=600)
    return d / "level.pzs", d / "law", gen.certificate


@pytest.fixture(scope="module")
def case2(tmp_path_factory):
    d = tmp_path_factory.mktemp("charges2")
    (d / "case2.pzs").write_text(CASE2)
    gen = generate(d / "case2.pzs", "small", d / "law", points=600)
    return d / "case2.pzs", d / "law", gen.certificate


def test_level_certificate_has_the_charges_left_entry_and_is_exact(level):
    _, law_dir, cert = level
    assert cert["state"] == ["leg.theta", "leg.omega", "onoff.u", "charges.left"]
    assert cert["box"]["charges.left"] == [0.0, 2.0]
    ex = cert["exactness"]
    assert cert["pruning"]["proved_exact"] and ex["exact_share"] == 1.0
    assert ex["final_box_met_share"] == 1.0 and ex["infeasible_points"] < ex["points"]
    assert ex["cross_checked_with_enumerate"]["agreed"] == ex["cross_checked_with_enumerate"]["points"]
    assert "#define PZC_CHARGES_LEFT 3" in (law_dir / "pzc_law.h").read_text()
    assert json.loads((law_dir / "certificate.json").read_text())["state"][-1] == "charges.left"


def test_level_law_decides_as_brute_force_within_the_charges_left(level):
    """At points of the law's tube (corners and random points, every charges-left value
    0..2) the compiled law's decision costs the brute-force optimum over the 2^(N-k)
    sequences whose closings fit what is left, and says "no feasible" where none does;
    the limit binds (some points are feasible with 2 left and not with 1)."""
    path, law_dir, _ = level
    task, box = _load(path)
    law = build_law(task, box)
    points, _ = law.verification_points(120, np.random.default_rng(2))
    c_law = toolchain.HostLaw(law_dir)
    try:
        feasible, binds = 0, 0
        for n, (k, x) in enumerate(points):
            p = law.prev_mode(x)
            if n % 3 == 0:
                feasible += assert_decides_as_brute_force(c_law, at_state(task, box, x, k, p), brute_level, k, x)
            if x[-1] == 2:
                fewer = x.copy()
                fewer[-1] = 1
                binds += int(c_law.decide(k, x)[0] >= 0 and c_law.decide(k, fewer)[0] < 0)
        assert feasible >= 20 and binds >= 3
    finally:
        c_law.close()


def test_a_q15_law_counts_the_charges_left_too(level, tmp_path):
    """q15 (exact integers at the int16 state it reads): charges.left is an int16 holding
    the count itself (scale 32768), so the law is exact with the limit as in double."""
    path, _, _ = level
    gen = generate(path, "small", tmp_path / "law", fmt="q15", points=600)
    cert = gen.certificate
    assert cert["state"][-1] == "charges.left" and cert["state_scale"][-1] == 32768.0
    ex = cert["exactness"]
    assert ex["exact_share"] == 1.0 and ex["final_box_met_share"] == 1.0 and ex["infeasible_points"] < ex["points"]


def test_charges_left_out_of_range_is_handled(level):
    """The C law with fewer than 0 closings left has no feasible sequence; with more
    than the limit it decides as with the limit (every stored candidate fits)."""
    path, law_dir, _ = level
    task, box = _load(path)
    c_law = toolchain.HostLaw(law_dir)
    try:
        x = np.array([0.0, 0.0, 0.0, 2.0])
        assert c_law.decide(0, x)[0] >= 0
        assert c_law.decide(0, np.array([0.0, 0.0, 0.0, -1.0]))[0] == -1
        assert c_law.decide(0, np.array([0.0, 0.0, 0.0, 7.0])) == c_law.decide(0, x)
    finally:
        c_law.close()


def test_a_law_with_the_entry_against_the_task_without_the_limit_is_a_usage_error(level, tmp_path):
    """`pzc simulate --law` with a law that reads charges.left on a task without the
    limit: the state names differ, said (exit 2), no traceback."""
    path, law_dir, _ = level
    other = tmp_path / "nolimit.pzs"
    other.write_text(LEVEL.replace("    limit    charges 2\n", ""))
    code, out, err = run_cli("simulate", other, "--task", "small", "--law", law_dir)
    assert code == 2 and out == "" and "Traceback" not in err
    assert "the law reads the state (leg.theta, leg.omega, onoff.u, charges.left)" in err
    assert "task 'small' has (leg.theta, leg.omega, onoff.u)" in err


def test_a_law_for_a_smaller_limit_is_a_usage_error(level, tmp_path):
    """`pzc simulate --law` with the law of `limit charges 2` on the task with limit 3:
    the loop would pass charges.left 3, outside the 0 .. 2 the law serves; said (exit 2)."""
    _, law_dir, _ = level
    other = tmp_path / "three.pzs"
    other.write_text(LEVEL.replace("limit    charges 2", "limit    charges 3"))
    code, out, err = run_cli("simulate", other, "--task", "small", "--law", law_dir)
    assert code == 2 and out == "" and "Traceback" not in err
    assert "the law serves charges.left 0 .. 2, task 'small' starts with `limit charges 3`" in err


def test_simulate_law_agrees_with_the_exact_loop(level):
    """The receding loop with the C law deciding (the charges left passed at each step)
    makes the exact loop's decisions and meets the box."""
    path, law_dir, _ = level
    code, out, err = run_cli("simulate", path, "--task", "small", "--law", law_dir, "--json")
    doc = json.loads(out)
    assert code == 0, err
    assert doc["ok"] and doc["disagreements"] == [] and doc["outside_box"] == []
    assert doc["same_sequence"] and doc["no_feasible"] == []


def test_open_loop_law_plans_with_the_full_limit(level, tmp_path):
    path, _, _ = level
    gen = generate(path, "small", tmp_path / "law", law="open-loop", points=300)
    cert = gen.certificate
    assert cert["box"]["charges.left"] == [2.0, 2.0]
    assert cert["exactness"]["exact_share"] == 1.0 and cert["exactness"]["final_box_met_share"] == 1.0


def test_case2_certificate_has_both_entries_and_is_exact(case2):
    _, _, cert = case2
    assert cert["state"][-2:] == ["charges.left", "charges.closed"]
    assert cert["box"]["charges.left"] == [0.0, 1.0] and cert["box"]["charges.closed"] == [0.0, 1.0]
    ex = cert["exactness"]
    assert cert["pruning"]["proved_exact"] and ex["exact_share"] == 1.0
    assert ex["final_box_met_share"] == 1.0 and ex["infeasible_points"] < ex["points"]
    assert ex["cross_checked_with_enumerate"]["agreed"] == ex["cross_checked_with_enumerate"]["points"]


def test_case2_law_decides_as_brute_force_within_the_charges_left(case2):
    """Case 2: at corners and random points of the box, each with charges left 0 or 1
    and the previous step in or out of a charge mode, the compiled law's decision costs
    the brute-force optimum over the 4^(N-k) mode sequences within the limit (from the
    previous step charges.closed says: staying in the charge mode is no new closing); at
    step 1 (4^5 sequences) and, for a few points, step 0 (4^6). charges.closed changes
    the decision at some of them."""
    from pzc.codegen.charges import ChargeCount

    path, law_dir, _ = case2
    task, box = _load(path)
    count = ChargeCount.of(task, "receding", closed_entry=True)
    rng = np.random.default_rng(7)
    pts = np.vstack([box.corners()[::3], box.sample(40, rng)])

    def brute(sub):
        energy, ok, seqs = _brute_force(sub)
        return energy, ok & (closings(sub, seqs) <= sub.charge_limit), seqs

    c_law = toolchain.HostLaw(law_dir)
    try:
        feasible, closed_matters = 0, 0
        cases = [(1, x) for x in pts[::4]] + [(0, x) for x in pts[-4:]]
        for (k, x), left in itertools.product(cases, (0, 1)):
            answers = []
            for closed in (0, 1):
                xx = np.concatenate([x, [left, closed]])
                prev = count.prev_closed if closed else count.prev_open
                feasible += assert_decides_as_brute_force(c_law, at_state(task, box, xx, k, prev), brute, k, xx)
                answers.append(c_law.decide(k, xx))
            closed_matters += int(answers[0] != answers[1])
        assert feasible >= 10 and closed_matters >= 3
    finally:
        c_law.close()


@pytest.fixture(scope="module")
def wide_case2(tmp_path_factory):
    """The Case-2 task over a family box that holds its receding trajectory, and its law
    (about 440 kB of tables: --max-bytes raised; 25-40 s on the loaded machine)."""
    d = tmp_path_factory.mktemp("charges-loop")
    spec = d / "wide.pzs"
    spec.write_text(CASE2.replace(
        "family   { theta -0.002 .. 0.002 rad; omega -2 .. 2 rad/s; u 0 .. 2 V; us 0 .. 5 V }",
        "family   { theta -0.002 .. 0.1 rad; omega -10 .. 150 rad/s; u 0 .. 20 V; us 0 .. 20 V }"))
    generate(spec, "small", d / "law", points=1000, max_bytes=10 ** 6)
    return spec, d / "law"


@pytest.mark.slow
@pytest.mark.parametrize("offset", ("0V", "0.5V", "-0.5V"))
def test_case2_law_in_the_loop_passes_charges_left_and_closed(wide_case2, offset):
    """Case 2 in the loop: the law serves the box at every step; the loop passes
    charges.left and charges.closed (1 after the charging step 0), and the law decides as
    the exact re-solver up to named exact ties (at step 1 the law stays in the charge
    mode, no new closing and no energy, where the exact remainder differs at the same
    energy)."""
    spec, law_dir = wide_case2
    code, out, err = run_cli("simulate", spec, "--task", "small", "--law", law_dir, "--json", f"--offset={offset}")
    doc = json.loads(out)
    assert code == 0, err
    assert doc["ok"] and doc["disagreements"] == [] and doc["no_feasible"] == [] and doc["outside_box"] == []
    assert doc["law_loop"]["closed"]["charges"] <= 1
    assert all(s["tie"] for s in doc["steps"] if s["law"] != s["exact"])


def test_a_limit_beyond_the_horizon_is_served_up_to_the_most_closings(tmp_path):
    """`limit charges 1000000` on a 12-step on-off task never binds: the law serves
    charges.left 0 .. 12 (one closing per step at most), decides as the law without the
    limit, and a loop with the task's own large limit is not refused."""
    from pzc.codegen.closed_loop import check_limit_fits

    spec = tmp_path / "big.pzs"
    spec.write_text(LEVEL.replace("limit    charges 2", "limit    charges 1000000"))
    gen = generate(spec, "small", tmp_path / "law", points=300)
    assert gen.certificate["box"]["charges.left"] == [0.0, 12.0]
    assert gen.certificate["exactness"]["exact_share"] == 1.0
    task, _ = _load(spec)
    check_limit_fits(task, gen.certificate["box"])  # no UsageError

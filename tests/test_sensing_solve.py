"""Exact batched re-solves of eq 4.7 (pzc.analysis.sensing_solve) against brute force.

Brute force here is independent of the package: itertools.product over all sequences,
the final state simulated step by step with x(k+1) = A x(k) + B u_on u(k) (eq 4.1
without noise) and the weighted error evaluated in state coordinates.
"""
from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest

from pzc.analysis.sensing_solve import (ChargeLimitedTable, ErrorTable, HorizonTooLong,
                                        MeetInTheMiddle, Resolver, TableTooLarge,
                                        charge_limit_mask, resolve)

# thesis section 4.4: the leg joint, 20 V, N = 25, x_d = (0.1 rad, 0), W as in the brief
A_T = np.array([[0.984, 9.795e-5], [-270.343, 0.955]])
B_T = np.array([1.273e-4, 2.527])
U_ON, N_T, XD_T, W_T = 20.0, 25, np.array([0.1, 0.0]), np.diag([5.3141e4, 1.0])
REL = 1e-9


def simulated_error(A, B, u_on, W, x_d, x0, u):
    x = np.array(x0, dtype=float)
    for uk in u:
        x = A @ x + B * u_on * uk
    d = x - x_d
    return float(d @ W @ d)


def brute(A, B, u_on, W, m, x_d, x0, allowed=None):
    """The least error over every sequence of length m (itertools.product)."""
    return min(simulated_error(A, B, u_on, W, x_d, x0, u)
               for u in itertools.product((0, 1), repeat=m) if allowed is None or allowed(u))


def rising(u, prev):
    return sum(1 for a, b in zip((prev,) + tuple(u[:-1]), u) if b == 1 and a == 0)


def random_system(rng, n):
    A = rng.normal(size=(n, n))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))
    B = rng.normal(size=n)
    R = rng.normal(size=(n, n))
    W = R @ R.T + 0.1 * np.eye(n)            # random SPD
    return A, B, float(rng.uniform(0.5, 3.0)), W, rng.normal(size=n)


def thesis_estimates(rng, S):
    """Estimates around the nominal state at T_u: x(0) ~ N(0, diag(0.1², 10²)) spread."""
    return rng.normal(size=(S, 2)) * [0.02, 5.0]


def code_of(seq):
    return int(sum(int(b) << j for j, b in enumerate(seq)))


@pytest.mark.parametrize("seed", range(6))
def test_table_matches_brute_force_on_random_systems(seed):
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 4)), int(rng.integers(1, 11))
    A, B, u_on, W, x_d = random_system(rng, n)
    x0 = rng.normal(size=(4, n))
    seqs, errors = ErrorTable(A, B, u_on, W, m, x_d).solve_batch(x0)
    assert seqs.shape == (4, m) and seqs.dtype == np.uint8
    for s in range(4):
        best = brute(A, B, u_on, W, m, x_d, x0[s])
        assert errors[s] == pytest.approx(best, rel=REL, abs=1e-12)
        # the returned sequence really has that error (ties: any optimum is accepted)
        got = simulated_error(A, B, u_on, W, x_d, x0[s], seqs[s])
        assert got == pytest.approx(best, rel=REL, abs=1e-12)


def test_thesis_joint_update_at_16_matches_brute_force():
    rng = np.random.default_rng(16)
    m = N_T - 16
    x0 = thesis_estimates(rng, 5)
    res = resolve(x0, A_T, B_T, U_ON, W_T, m, XD_T)
    assert res.method == "enumerate-kd" and res.sequences.shape == (5, m)
    for s in range(5):
        best = brute(A_T, B_T, U_ON, W_T, m, XD_T, x0[s])
        assert res.errors[s] == pytest.approx(best, rel=REL)


def test_semidefinite_weight_uses_fewer_dimensions_and_stays_exact():
    rng = np.random.default_rng(3)
    W = np.diag([5.3141e4, 0.0])                  # only the angle counts
    table = ErrorTable(A_T, B_T, U_ON, W, 8, XD_T)
    assert table.points.shape[1] == 1
    x0 = thesis_estimates(rng, 3)
    _, errors = table.solve_batch(x0)
    for s in range(3):
        assert errors[s] == pytest.approx(brute(A_T, B_T, U_ON, W, 8, XD_T, x0[s]), rel=REL, abs=1e-15)


@pytest.mark.parametrize("max_rises,prev", [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)])
def test_charge_limit_matches_brute_force(max_rises, prev):
    rng = np.random.default_rng(10 * max_rises + prev)
    m = 8
    x0 = thesis_estimates(rng, 4)
    table = ChargeLimitedTable(A_T, B_T, U_ON, W_T, m, XD_T, max_rises)
    seqs, errors = table.solve_batch(x0, prev)
    for s in range(4):
        assert rising(tuple(seqs[s]), prev) <= max_rises
        best = brute(A_T, B_T, U_ON, W_T, m, XD_T, x0[s],
                        allowed=lambda u: rising(u, prev) <= max_rises)
        assert errors[s] == pytest.approx(best, rel=REL)


def test_charge_limit_mask_counts_the_edge_from_the_previous_input():
    mask0, mask1 = charge_limit_mask(3, 1, 0), charge_limit_mask(3, 1, 1)
    for code in range(8):
        u = tuple((code >> j) & 1 for j in range(3))
        assert mask0[code] == (rising(u, 0) <= 1)
        assert mask1[code] == (rising(u, 1) <= 1)
    assert not mask0[code_of((1, 0, 1))] and mask1[code_of((1, 0, 1))]


def test_per_sample_previous_input_dispatches_to_its_table():
    rng = np.random.default_rng(5)
    x0, prev = thesis_estimates(rng, 6), np.array([0, 1, 0, 1, 1, 0])
    table = ChargeLimitedTable(A_T, B_T, U_ON, W_T, 7, XD_T, 1)
    _, errors = table.solve_batch(x0, prev)
    for p in (0, 1):
        _, alone = table.tables[p].solve_batch(x0[prev == p])
        assert np.array_equal(errors[prev == p], alone)


@pytest.mark.parametrize("m", [14, 16, 18])
def test_meet_in_the_middle_equals_enumeration(m):
    rng = np.random.default_rng(m)
    x0 = thesis_estimates(rng, 40)
    _, e_table = ErrorTable(A_T, B_T, U_ON, W_T, m, XD_T).solve_batch(x0)
    mitm = MeetInTheMiddle(A_T, B_T, U_ON, W_T, m, XD_T, right_bits=m // 2 + 1)
    assert mitm.m1 + mitm.m2 == m and mitm.m1 > 0
    seqs, e_mitm = mitm.solve_batch(x0)
    np.testing.assert_allclose(e_mitm, e_table, rtol=REL, atol=1e-15)
    np.testing.assert_allclose(mitm.problem.errors(x0, seqs), e_mitm, rtol=REL, atol=1e-15)


@pytest.mark.parametrize("max_rises", [0, 1, 3])
def test_meet_in_the_middle_with_charge_limit_equals_enumeration(max_rises):
    rng = np.random.default_rng(max_rises)
    m, x0 = 14, thesis_estimates(rng, 30)
    prev = rng.integers(0, 2, size=30)
    table = ChargeLimitedTable(A_T, B_T, U_ON, W_T, m, XD_T, max_rises)
    mitm = MeetInTheMiddle(A_T, B_T, U_ON, W_T, m, XD_T, max_rises=max_rises, right_bits=7)
    _, e_table = table.solve_batch(x0, prev)
    seqs, e_mitm = mitm.solve_batch(x0, prev)
    np.testing.assert_allclose(e_mitm, e_table, rtol=REL, atol=1e-15)
    assert all(rising(tuple(s), p) <= max_rises for s, p in zip(seqs, prev))


@pytest.mark.parametrize("samples_hint", [1, 1000])
def test_meet_in_the_middle_default_split_is_exact(samples_hint):
    # the split chosen from the measured costs for the batch size, not given
    rng = np.random.default_rng(samples_hint)
    x0 = thesis_estimates(rng, 10)
    res = Resolver(A_T, B_T, U_ON, W_T, 15, XD_T, method="meet-in-the-middle", samples_hint=samples_hint)
    assert 0 <= res.solver.m1 <= 15 and res.solver.m1 + res.solver.m2 == 15
    _, e_table = ErrorTable(A_T, B_T, U_ON, W_T, 15, XD_T).solve_batch(x0)
    np.testing.assert_allclose(res.solve(x0).errors, e_table, rtol=REL, atol=1e-15)


def test_degenerate_horizons():
    seqs, errors = ErrorTable(A_T, B_T, U_ON, W_T, 0, XD_T).solve_batch([[0.1, 0.0]])
    assert seqs.shape == (1, 0) and errors[0] == pytest.approx(0.0, abs=1e-15)
    one = resolve([[0.0]], [[0.9]], [1.0], 1.0, [[2.0]], 5, [3.0], method="meet-in-the-middle")
    assert one.errors[0] == pytest.approx(brute(np.array([[0.9]]), np.array([1.0]), 1.0,
                                                np.array([[2.0]]), 5, np.array([3.0]), [0.0]), rel=REL)


def test_ties_any_optimal_sequence_is_accepted():
    # B = 0 in the weighted directions: every sequence gives the same final state
    A, B, W = np.eye(2) * 0.9, np.array([1.0, 0.0]), np.diag([0.0, 1.0])
    x0 = np.array([[0.3, 2.0]])
    for method in ("enumerate-kd", "meet-in-the-middle"):
        res = Resolver(A, B, 1.0, W, 6, [0.0, 1.0], method=method, right_bits=3).solve(x0)
        assert res.errors[0] == pytest.approx((0.9 ** 6 * 2.0 - 1.0) ** 2, rel=REL)
    # two equal columns: (1,0) and (0,1) reach the same point, both optimal
    A, B = np.eye(1), np.array([1.0])
    res = resolve(np.array([[0.0]]), A, B, 1.0, [[1.0]], 2, [1.0])
    assert res.errors[0] == pytest.approx(0.0, abs=1e-15) and res.sequences[0].sum() == 1


def test_resolve_picks_the_method_by_horizon_and_refuses_above_the_limits():
    rng = np.random.default_rng(7)
    x0 = thesis_estimates(rng, 3)
    assert Resolver(A_T, B_T, U_ON, W_T, 9, XD_T).method == "enumerate-kd"
    with pytest.raises(TableTooLarge, match="m = 23"):
        ErrorTable(A_T, B_T, U_ON, W_T, 23, XD_T)
    with pytest.raises(TableTooLarge):
        Resolver(A_T, B_T, U_ON, W_T, 23, XD_T, method="enumerate-kd")
    with pytest.raises(HorizonTooLong, match="limited to m = 40"):
        resolve(x0, A_T, B_T, U_ON, W_T, 41, XD_T)
    forced = resolve(x0, A_T, B_T, U_ON, W_T, 10, XD_T, method="meet-in-the-middle")
    assert forced.method == "meet-in-the-middle"
    np.testing.assert_allclose(forced.errors, resolve(x0, A_T, B_T, U_ON, W_T, 10, XD_T).errors,
                               rtol=REL)


def test_long_horizon_runs_meet_in_the_middle_and_beats_every_shorter_update():
    # m = 24 > 22: meet in the middle; its optimum is no worse than the best sequence
    # that is off for the first 10 steps (an exact 14-step table from the later state)
    rng = np.random.default_rng(24)
    x0 = thesis_estimates(rng, 4)
    mitm = Resolver(A_T, B_T, U_ON, W_T, 24, XD_T, right_bits=14)
    res = mitm.solve(x0)
    assert res.method == "meet-in-the-middle" and res.sequences.shape == (4, 24)
    np.testing.assert_allclose(mitm.problem.errors(x0, res.sequences), res.errors, rtol=REL)
    later = x0 @ np.linalg.matrix_power(A_T, 10).T
    _, e_late = ErrorTable(A_T, B_T, U_ON, W_T, 14, XD_T).solve_batch(later)
    assert np.all(res.errors <= e_late * (1 + REL))


def test_bad_inputs_are_explained():
    with pytest.raises(ValueError, match="positive semidefinite"):
        ErrorTable(A_T, B_T, U_ON, np.diag([1.0, -1.0]), 4, XD_T)
    with pytest.raises(ValueError, match="allows no input sequence"):
        ErrorTable(A_T, B_T, U_ON, W_T, 3, XD_T, mask=np.zeros(8, bool))
    with pytest.raises(ValueError, match="shape"):
        ErrorTable(A_T, B_T, U_ON, W_T, 3, XD_T).solve_batch(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="previous input"):
        ChargeLimitedTable(A_T, B_T, U_ON, W_T, 3, XD_T, 1).solve_batch(np.zeros((1, 2)), 2)


def test_benchmark_quick_agrees(capsys):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import sensing_resolve

    # S = 50 estimates, every method (and one pzc osqp / enumerate solve) agrees
    out = sensing_resolve.main(["--quick", "--pzc-samples", "1"])
    assert out["disagreements"] == 0 and out["samples"] == 50 and out["checked"]
    assert {"reuse", "rebuild", "exhaustive", "batched", "pzc osqp"} <= set(out["rows"])
    assert "ratio to reuse" in capsys.readouterr().out

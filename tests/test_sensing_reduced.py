"""Sensor scheduling mathematics (thesis chapter IV, App. A/B) against independent checks.

Brute loops written here from the equations (step-by-step filter, Joseph form A.3),
the B.4 identity, a Monte Carlo of the unconstrained linear closed loop, and the
section 4.4 numbers in both readings of its parameters.
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from pzc.analysis.sensing import (StochasticPlant, estimate_distribution, estimate_update,
                                  full_measurement_curve, measurement_update, predict,
                                  prior_covariance, reduced_covariance, scan,
                                  schedule_covariances, section_4_4,
                                  single_measurement_curve)
from pzc.analysis.sensing.kalman import matrix_powers
from pzc.analysis.sensing.montecarlo import cancelling_inputs, linear_closed_loop


def sig4(x: float) -> float:
    return float(f"{x:.4g}")


# ---------------------------------------------------------------- brute references

def brute_objective(plant: StochasticPlant, times) -> float:
    """Step-by-step covariance of x(N) - E[x(N) | y], Joseph-form corrections (eq A.3)."""
    A, C, R, G = plant.A, plant.C, plant.R, plant.Bw @ plant.Q @ plant.Bw.T
    P = plant.P0.copy()
    for k in range(plant.N):
        if k in times:
            K = P @ C.T @ np.linalg.pinv(C @ P @ C.T + R)
            IKC = np.eye(plant.n) - K @ C
            P = IKC @ P @ IKC.T + K @ R @ K.T
        P = A @ P @ A.T + G
    return float(np.trace(plant.W @ P))


def literal_eq_4_14(plant: StochasticPlant, T: int) -> float:
    """Eq 4.14 / A.4 term by term, with P_T from eq 4.6 written as a loop."""
    A, C, R, G, N = plant.A, plant.C, plant.R, plant.G, plant.N
    mp = np.linalg.matrix_power
    PT = mp(A, T) @ plant.P0 @ mp(A, T).T + sum(mp(A, i) @ G @ mp(A, i).T for i in range(T))
    total = mp(A, N) @ plant.P0 @ mp(A, N).T
    total = total + sum(mp(A, N - 1 - i) @ G @ mp(A, N - 1 - i).T for i in range(N))
    gain_term = PT @ C.T @ np.linalg.inv(C @ PT @ C.T + R) @ C @ PT
    total = total - mp(A, N - T) @ gain_term @ mp(A, N - T).T
    return float(np.trace(plant.W @ total))


def naive_eq_4_18(plant: StochasticPlant, times) -> float:
    """Eq 4.18 read with P_{T_j} from eq 4.6 for every j (no earlier measurement): wrong."""
    A, N, C, R = plant.A, plant.N, plant.C, plant.R
    mp = np.linalg.matrix_power
    total = prior_covariance(plant, N)
    for T in times:
        PT = prior_covariance(plant, T)
        red = PT @ C.T @ np.linalg.inv(C @ PT @ C.T + R) @ C @ PT
        total = total - mp(A, N - T) @ red @ mp(A, N - T).T
    return float(np.trace(plant.W @ total))


@pytest.fixture(scope="module")
def check():
    return section_4_4("check", 10.0)


@pytest.fixture(scope="module")
def printed():
    return section_4_4("printed", 10.0)


# ---------------------------------------------------------------- model

def test_plant_defaults_and_validation(check):
    assert check.Bw.shape == (2, 1) and np.allclose(check.Bw[:, 0], check.B)
    assert np.allclose(check.G, 10.0 * np.outer(check.B, check.B))
    assert np.allclose(check.W, np.diag([5.3141e4, 1.0])) and check.u_on == 20.0
    assert np.allclose(check.x0, 0) and check.N == 25
    with pytest.raises(ValueError):
        check.with_(B=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        check.with_(R=np.eye(2))
    with pytest.raises(ValueError):
        section_4_4("other")
    with pytest.raises((AttributeError, TypeError)):
        check.N = 3
    with pytest.raises(ValueError):
        check.A[0, 0] = 1.0


def test_readings_differ_only_in_the_initial_angle(check, printed):
    assert np.allclose(check.P0, np.diag([1e-4, 100.0]))
    assert np.allclose(printed.P0, np.diag([1e-2, 100.0]))
    assert np.allclose(check.R, [[1e-4]]) and np.allclose(section_4_4(disturbance_var=50).Q, 50)


# ---------------------------------------------------------------- kalman

def test_gain_full_noiseless_measurement_removes_everything(check):
    full = check.full_measurement()
    K, post = measurement_update(full, prior_covariance(full, 7))
    assert np.allclose(K, np.eye(2)) and np.allclose(post, 0, atol=1e-12)


def test_schedule_recursion_matches_brute_step_loop(check):
    times = np.array([[3, 9, 16], [0, 1, 24], [16, 17, 18]])
    cov = schedule_covariances(check, times)
    for row, final in zip(times, cov.final):
        assert np.isclose(np.trace(check.W @ final), brute_objective(check, set(row)), rtol=1e-10)
    assert np.allclose(cov.priors[:, 0], prior_covariance(check, times[:, 0]))   # eq 4.6
    with pytest.raises(ValueError):
        schedule_covariances(check, [5, 5])
    with pytest.raises(ValueError):
        schedule_covariances(check, [25])


def test_estimate_update_and_predict_vectorised_match_loops(check):
    rng = np.random.default_rng(0)
    xhat, y, u = rng.normal(size=(5, 2)), rng.normal(size=(5, 1)), rng.normal(size=7)
    K = schedule_covariances(check, [4]).gains[0, 0]
    got = estimate_update(check, xhat, y, K)
    for s in range(5):
        assert np.allclose(got[s], xhat[s] + K @ (y[s] - check.C @ xhat[s]))   # eq 4.4
        x = xhat[s]
        for k in range(7):
            x = check.A @ x + check.B * u[k]
        assert np.allclose(predict(check, xhat, u)[s], x)                      # eq 4.3 / 4.5


def test_estimate_distribution_matches_simulation(check):
    """Mean (eq 4.19) and covariance of x_hat(T_a/T_a) under nominal inputs."""
    rng, S, times = np.random.default_rng(1), 40000, [10, 16]
    u = np.where(np.arange(25) % 3 == 0, check.u_on, 0.0)
    mean, cov = estimate_distribution(check, times, u)
    gains = schedule_covariances(check, times).gains[0]
    x = rng.multivariate_normal(check.x0, check.P0, S)
    xhat = np.zeros_like(x)
    for k in range(17):
        if k in times:
            y = x @ check.C.T + rng.normal(0, 0.01, (S, 1))
            xhat = estimate_update(check, xhat, y, gains[times.index(k)])
        if k == 16:
            break
        x = x @ check.A.T + check.B * (u[k] + rng.normal(0, np.sqrt(10), (S, 1)))
        xhat = xhat @ check.A.T + check.B * u[k]
    assert np.allclose(xhat.mean(0), mean, atol=4 * np.sqrt(np.diag(cov) / S))
    scale = np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    assert np.all(np.abs(np.cov(xhat.T) - cov) / scale < 0.03)   # sampling error ~ 1/sqrt(S)


# ---------------------------------------------------------------- reduced objective

@pytest.mark.parametrize("reading", ["check", "printed"])
def test_scan_matches_brute_loops_for_one_and_two_times(reading):
    plant = section_4_4(reading)
    one, two = scan(plant, 1), scan(plant, 2)
    assert len(one.times) == 25 and len(two.times) == 300
    for (T,), val in zip(one.times, one.objective):
        assert np.isclose(val, literal_eq_4_14(plant, T), rtol=1e-9)           # eq 4.14
        assert np.isclose(val, brute_objective(plant, {T}), rtol=1e-9)         # eq A.3
    for (T1, T2), val in zip(two.times, two.objective):
        assert np.isclose(val, brute_objective(plant, {T1, T2}), rtol=1e-9)    # eq B.4
    brute_best = min(itertools.combinations(range(25), 2),
                     key=lambda c: brute_objective(plant, set(c)))
    assert two.best_times == brute_best


def test_general_a_and_batching(check):
    three = scan(check, 3, batch=333)
    assert len(three.times) == 2300 and np.all(np.diff(three.times, axis=1) > 0)
    for idx in np.random.default_rng(2).choice(len(three.times), 25, replace=False):
        assert np.isclose(three.objective[idx], brute_objective(check, set(three.times[idx])),
                          rtol=1e-9)
    assert np.allclose(three.objective, scan(check, 3).objective)
    # more measurements never hurt the reduced objective
    assert scan(check, 1).best_value > scan(check, 2).best_value > three.best_value


def test_b4_sum_of_reductions_is_the_exact_filter_covariance(check):
    """The per-measurement sum of B.4 / 4.16 telescopes to the recursion's final covariance."""
    times = np.array(list(itertools.combinations(range(0, 25, 3), 3)))
    assert np.allclose(reduced_covariance(check, times),
                       schedule_covariances(check, times).final, rtol=1e-10, atol=1e-10)


def test_naive_reading_of_4_18_double_counts(check):
    """With eq 4.6 priors for every time the second measurement is over-credited."""
    right = scan(check, 2).value(16, 17)
    naive = naive_eq_4_18(check, [16, 17])
    assert naive < 0.8 * right
    mc = linear_closed_loop(check, [16, 17], 20000, rng=5)
    assert abs(mc.mean - right) < 4 * mc.standard_error < abs(mc.mean - naive)


# ---------------------------------------------------------------- section 4.4 numbers

def test_check_reading_reproduces_the_thesis_numbers(check):
    one, two = scan(check, 1), scan(check, 2)
    high = section_4_4("check", 50.0)
    assert one.best_times == (16,) and sig4(one.best_value) == 406.1
    assert two.best_times == (16, 17) and sig4(two.best_value) == 351.0
    assert sig4(scan(high, 2).value(17, 23)) == 1404
    for got, want in [(one.best_value, 406.1), (two.best_value, 351.0),
                      (scan(high, 2).value(17, 23), 1404)]:
        assert abs(got / want - 1) < 1e-3
    # and to the thesis's printed 405.4 / 349.5 / 1400 within 0.5 %
    for got, thesis in [(one.best_value, 405.4), (two.best_value, 349.5),
                        (scan(high, 2).value(17, 23), 1400)]:
        assert abs(got / thesis - 1) < 5e-3


def test_check_reading_higher_disturbance_shift(check):
    """4.4.2.3: unconstrained best is 18/24; leaving n = 2 update steps gives 17/23."""
    high = section_4_4("check", 50.0)
    free, left = scan(high, 2), scan(high, 2, latest=high.N - high.n)
    assert free.best_times == (18, 24) and sig4(free.best_value) == 1280
    assert left.best_times == (17, 23) and sig4(left.best_value) == 1404
    assert scan(high, 1).best_times == (16,) and sig4(scan(high, 1).best_value) == 1519


def test_printed_reading_numbers(printed):
    one, two = scan(printed, 1), scan(printed, 2)
    assert one.best_times == (17,) and sig4(one.best_value) == 453.0
    assert sig4(one.value(16)) == 471.9
    assert two.best_times == (16, 17) and sig4(two.best_value) == 366.2
    high = section_4_4("printed", 50.0)
    free, left = scan(high, 2), scan(high, 2, latest=23)
    assert free.best_times == (18, 24) and sig4(free.best_value) == 1306
    assert left.best_times == (18, 23) and sig4(left.best_value) == 1428
    assert sig4(free.value(17, 23)) == 1429


def test_full_measurement_curve_eq_4_22(check):
    curve = full_measurement_curve(check)
    # the generic path with C = I, R = 0 is eq 4.22; independent of P0 (both readings)
    assert np.allclose(curve, single_measurement_curve(check.full_measurement()), rtol=1e-9)
    assert np.allclose(curve, full_measurement_curve(section_4_4("printed")))
    assert np.all(np.diff(curve) < 0)        # keeps falling: "measure at N-1"
    step = np.abs(np.diff(curve)) / curve[:-1]
    flat = [T for T in range(8, 24) if step[T - 1] < 0.02 and step[T] < 0.02]
    assert flat == [15, 16, 17]                              # interior of 14..18
    assert [T for T in range(8, 24) if step[T] < 0.02] == [14, 15, 16, 17]
    assert curve[14] / curve[18] - 1 < 0.04                  # 14..18 within 4 %
    assert [sig4(v) for v in curve[[14, 16, 18, 21, 24]]] == [267.3, 262.0, 257.0, 204.7, 63.87]


# ---------------------------------------------------------------- Monte Carlo

@pytest.mark.parametrize("times,update", [([16], None), ([16], 19), ([16, 17], None),
                                          ([4, 11, 20], None)])
def test_monte_carlo_linear_closed_loop_matches_formula(check, times, update):
    u_nom = np.where(np.arange(25) < 12, check.u_on, 0.0)
    mc = linear_closed_loop(check, times, 20000, rng=sum(times), u_nominal=u_nom,
                            update_time=update)
    want = scan(check, len(times)).value(*times)
    assert abs(mc.mean - want) < 4 * mc.standard_error
    assert mc.standard_error < 0.02 * want


def test_monte_carlo_full_measurement_and_cancelling_inputs(check):
    full = check.full_measurement()
    mc = linear_closed_loop(full, [18], 20000, rng=3)
    assert abs(mc.mean - full_measurement_curve(check)[18]) < 4 * mc.standard_error
    xhat = np.random.default_rng(0).normal(size=(3, 2))
    u = cancelling_inputs(check, xhat, 20)
    assert np.allclose(predict(check, xhat, u), check.x_d)


# ---------------------------------------------------------------- plots

def test_plots_write_png_files(tmp_path):
    from pzc.analysis.sensing.plots import write_section_4_4_plots
    paths = write_section_4_4_plots(tmp_path, "printed")
    assert [p.name for p in paths] == ["fig4_2_printed.png", "fig4_3_printed.png",
                                       "fig4_5_printed.png", "fig4_6_printed.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000

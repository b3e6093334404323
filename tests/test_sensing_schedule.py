"""`pzc schedule`: the three-step strategy of thesis 4.3 on examples/sensing.pzs (4.4)."""
import json

import numpy as np
import pytest

import pzc.pipeline as api
from pzc.analysis.sensing import section_4_4
from pzc.analysis.sensing.from_spec import stochastic_plant
from pzc.analysis.sensing.onoff import onoff_closed_loop
from pzc.analysis.sensing.schedule import brute_force_pairs
from pzc.analysis.sensing.schedule_task import schedule, summary
from conftest import EXAMPLES, run_cli

EXAMPLE = EXAMPLES / "sensing.pzs"


@pytest.fixture(scope="module")
def spec():
    return api.load(EXAMPLE)


def test_the_spec_gives_the_section_4_4_plant(spec):
    """The language path builds the same StochasticPlant as the library's constructor."""
    t = spec.tasks["single"]
    plant = stochastic_plant(spec, t, api.build(spec, "single").switched)
    ref = section_4_4("check")
    for name in ("A", "B", "C", "R", "P0", "W", "x_d", "Bw"):
        assert np.allclose(getattr(plant, name), getattr(ref, name), rtol=1e-4, atol=1e-12), name
    assert plant.Q[0, 0] == pytest.approx(10.0, rel=1e-4) and plant.N == 25 and plant.u_on == 20


@pytest.mark.parametrize("task, times, updates, expected, mc, assumption, holds", [
    ("single", (16,), (16,), 406.07, 406.27, 2.157, True),          # thesis 405.4 / 404.1 / 2.346
    ("two", (16, 17), (17,), 351.01, 358.78, 9.320, True),          # thesis 349.5 / 350.3
    ("high_one_update", (17, 23), (23,), 1404.25, 2353.4, 940.35, False),   # thesis 1400 / 1802.3 / 325.8
    ("high_two_updates", (17, 23), (17, 23), 1404.25, 1591.5, 196.16, False),  # thesis 1565.5 / 138.1
    ("single_printed", (17,), (17,), 453.05, 1813.3, 1368.8, False),  # the printed 0.1 rad
])
def test_three_steps(spec, task, times, updates, expected, mc, assumption, holds):
    found, result = schedule(spec, task)
    assert result.ok and result.status == "optimal"
    assert found.times == times and found.update_times == updates
    assert found.expected == pytest.approx(expected, rel=2e-4)
    assert found.monte_carlo.mean == pytest.approx(mc, rel=2e-3)
    assert found.monte_carlo.assumption_mean == pytest.approx(assumption, rel=3e-3)
    assert found.assumption_holds is holds
    # feedback always beats the open loop on the same samples
    assert found.monte_carlo.mean < found.open_loop_error


def test_integer_updates_are_the_exact_optimum():
    """Each update of the Monte Carlo is the brute-force optimum over all 2^m on-off
    continuations from its own estimate (eq 4.7), and the assumption term is its error."""
    import itertools

    p = section_4_4("check")
    mc = onoff_closed_loop(p, [20], np.zeros(25, dtype=np.uint8), 30, rng=5)
    m = 5
    Ak = [np.linalg.matrix_power(p.A, k) for k in range(m + 1)]
    gamma = np.stack([Ak[m - 1 - i] @ p.B for i in range(m)], axis=1) * p.u_on
    seqs = np.array(list(itertools.product((0, 1), repeat=m)), float)
    for xhat, chosen, err in zip(mc.estimates, mc.updates, mc.assumption):
        finals = xhat @ Ak[m].T + seqs @ gamma.T - p.x_d
        errors = np.einsum("si,ij,sj->s", finals, p.W, finals)
        mine = xhat @ Ak[m].T + gamma @ chosen - p.x_d
        assert mine @ p.W @ mine == pytest.approx(errors.min(), rel=1e-9, abs=1e-12)
        assert err == pytest.approx(errors.min(), rel=1e-9, abs=1e-12)


def test_brute_force_pairs_agree_with_the_reduced_choice():
    """Fig 4.4 on fewer samples: the best (T_l, T_u) pair measures at the reduced
    objective's time 16 or its neighbours, and updating later than ~T_l + 3 costs."""
    p = section_4_4("check")
    from pzc.analysis.sensing_solve import Resolver

    nominal = Resolver(p.A, p.B, p.u_on, p.W, p.N, p.x_d).solve(p.x0[None, :]).sequences[0]
    grid = brute_force_pairs(p, nominal, 2000, seed=3)
    T_l, T_u = np.unravel_index(np.nanargmin(grid), grid.shape)
    assert 14 <= T_l <= 18 and T_l <= T_u <= T_l + 3
    assert grid[16, 16] < 1.02 * np.nanmin(grid)
    assert grid[16, 24] > 1.5 * grid[16, 16]  # one step left: the assumption breaks


def test_cli_text_json_and_plot(tmp_path):
    png = tmp_path / "fig43.png"
    code, out, err = run_cli("schedule", str(EXAMPLE), "--task", "single", "--json", "--plot", str(png))
    assert code == 0, err
    data = json.loads(out)
    assert data["step2"]["measurement_times"] == [16]
    assert data["step3"]["assumption_holds"] is True and data["step3"]["method"] == "enumerate-kd"
    assert data["integer_problems"] == {"reduced_strategy": 20001,
                                        "brute_force_single_measurement": 500001}
    assert png.stat().st_size > 5000
    code, out, _ = run_cli("schedule", str(EXAMPLE), "--task", "high_one_update")
    assert code == 1 and "does NOT hold" in out


def test_a_task_without_sensor_is_refused(tmp_path):
    code, _, err = run_cli("schedule", "examples/table21.pzs")
    assert code == 2 and "error[E-unsupported]" in err and "Traceback" not in err


def test_update_reduction_procedure():
    """4.3 case 2: with the variance of 10 V² one update at 17 suffices for (16, 17);
    with 50 V² even updates at 17 and 23 leave too large an assumption term."""
    from pzc.analysis.sensing.reduced import reduced_objective
    from pzc.analysis.sensing.schedule import reduce_updates
    from pzc.analysis.sensing_solve import Resolver

    for var, times, want, holds in ((10.0, (16, 17), (17,), True), (50.0, (17, 23), (17, 23), False)):
        p = section_4_4("check", disturbance_var=var)
        nominal = Resolver(p.A, p.B, p.u_on, p.W, p.N, p.x_d).solve(p.x0[None, :]).sequences[0]
        expected = float(reduced_objective(p, [list(times)])[0])
        plan = reduce_updates(p, times, nominal, 5000, 1, 0, expected)
        assert plan.update_times == want and plan.holds is holds
        assert (plan.monte_carlo.assumption_mean <= 0.05 * expected) is holds


def test_time_responses_show_the_feedback():
    """Figs 4.7/4.8: on the worst open-loop sample, feedback ends nearer the target."""
    from pzc.analysis.sensing.responses import responses
    from pzc.analysis.sensing_solve import Resolver

    p = section_4_4("check")
    nominal = Resolver(p.A, p.B, p.u_on, p.W, p.N, p.x_d).solve(p.x0[None, :]).sequences[0]
    data = responses(p, nominal, 1000, 1)
    final = {k: v[-1] - p.x_d for k, v in data["states"].items()}
    err = {k: float(e @ p.W @ e) for k, e in final.items()}
    assert err["nominal"] < 1e-3
    assert err["one measurement (16)"] < 0.5 * err["open loop"]
    assert err["two measurements (16, 17)"] < 0.5 * err["open loop"]


def test_cli_brute_force_on_two_workers_reduce_updates_and_plots(tmp_path):
    small = tmp_path / "sensing.pzs"
    small.write_text(EXAMPLE.read_text().replace("montecarlo 20000", "montecarlo 300"))
    code, out, err = run_cli("schedule", str(small), "--task", "single", "--json", "--brute-force",
                             "--workers", "2", "--reduce-updates", "--responses", str(tmp_path / "r.png"),
                             "--full-measurement", str(tmp_path / "f.png"))
    assert code == 0, err
    data = json.loads(out)
    brute = data["brute_force"]
    assert 14 <= brute["best"][0] <= 18 and brute["integer_problems"] == 1 + 300 * 325
    assert data["update_reduction"]["update_times"] == [16]
    assert (tmp_path / "r.png").stat().st_size > 5000 and (tmp_path / "f.png").stat().st_size > 5000


def test_energy_first_step_one_trades_error_for_switches(spec):
    """Section 4.5: step 1 at minimum energy (one 0.4 ms pulse, 400 nJ) instead of minimum
    error; measured at 16 and updated at 20, the Monte Carlo needs far fewer switches
    (2.34 against 12.7 per sample; thesis 2 against 6) for a larger error (589 against 444)."""
    energy, r1 = schedule(spec, "energy_first")
    error, r2 = schedule(spec, "single_late")
    assert r1.charges == 1 and r1.energy_J == pytest.approx(400e-9, rel=1e-6)
    assert energy.update_times == error.update_times == (20,)
    ce, se = energy.monte_carlo.switching()
    cr, sr = error.monte_carlo.switching()
    assert (round(se, 2), round(sr, 2)) == (2.34, 12.70) and ce < cr
    assert energy.monte_carlo.mean == pytest.approx(589.1, rel=2e-3)
    assert error.monte_carlo.mean == pytest.approx(443.6, rel=2e-3)


def test_full_measurement_curve_rises_once_the_update_has_too_few_steps():
    """Fig 4.2: nearly flat for T_l = 14..21 (264 to 304, within 20 %), then the on-off update cannot steer:
    the Monte Carlo rises after 21 while eq 4.22 keeps falling."""
    from pzc.analysis.sensing.schedule import full_measurement_mc
    from pzc.analysis.sensing_solve import Resolver

    p = section_4_4("check")
    nominal = Resolver(p.A, p.B, p.u_on, p.W, p.N, p.x_d).solve(p.x0[None, :]).sequences[0]
    formula, mc = full_measurement_mc(p, nominal, 5000, 1)
    at = lambda T: mc[T - 8]  # noqa: E731
    assert np.all(np.diff(formula) < 0)
    assert max(at(T) for T in range(14, 22)) < 1.2 * min(at(T) for T in range(14, 22))
    assert at(22) > 1.5 * at(16) and 14 <= int(np.argmin(mc)) + 8 <= 16


@pytest.mark.slow
def test_brute_force_on_an_existing_dask_scheduler_equals_inline():
    from distributed import LocalCluster

    from pzc.analysis.sensing_solve import Resolver

    p = section_4_4("check")
    nominal = Resolver(p.A, p.B, p.u_on, p.W, p.N, p.x_d).solve(p.x0[None, :]).sequences[0]
    inline = brute_force_pairs(p, nominal, 200, seed=4)
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        remote = brute_force_pairs(p, nominal, 200, seed=4, scheduler=cluster.scheduler_address)
    assert np.array_equal(np.isnan(inline), np.isnan(remote))
    assert np.allclose(inline[~np.isnan(inline)], remote[~np.isnan(remote)], rtol=1e-12)


def test_per_signal_process_noise_adds_disturbance_columns(spec, tmp_path):
    """`disturbance noise omega 5 rad/s` next to the input noise: Bw = [B, e_omega],
    Q = diag(10, 25); more noise can only raise the reduced objective."""
    text = EXAMPLE.read_text().replace(
        "    disturbance noise input 3.1623 V\n    disturbance seed 1\n    sensor   theta 0.01 rad\n    montecarlo 20000\n}\n\n# 4.4.2.2",
        "    disturbance noise input 3.1623 V, omega 5 rad/s\n    disturbance seed 1\n    sensor   theta 0.01 rad\n    montecarlo 2000\n}\n\n# 4.4.2.2", 1)
    assert "omega 5 rad/s" in text
    (tmp_path / "s.pzs").write_text(text)
    noisy = api.load(tmp_path / "s.pzs")
    plant = stochastic_plant(noisy, noisy.tasks["single"], api.build(noisy, "single").switched)
    assert np.allclose(plant.Bw[:, 1], [0, 1]) and np.allclose(np.diag(plant.Q), [10.0, 25.0], rtol=1e-4)
    found, _ = schedule(noisy, "single")
    assert found.expected > schedule(spec, "single")[0].expected


def test_milp_fallback_equals_the_tables(spec):
    """Beyond 40 remaining steps each update is its own `minimize error` task through the
    compiler; on a short remainder it must agree with the exact tables."""
    from pzc.analysis.sensing.milp_resolve import MilpResolver
    from pzc.analysis.sensing.schedule import resolver_factory
    from pzc.analysis.sensing_solve import Resolver

    discrete = api.build(spec, "single").switched
    p = section_4_4("check")
    xhat = np.array([0.08, 5.0]) + np.random.default_rng(0).normal(size=(3, 2)) * [0.01, 20]
    milp = MilpResolver(discrete, 14).solve(xhat, prev=[0, 1, 0])
    table = Resolver(p.A, p.B, p.u_on, p.W, 11, p.x_d).solve(xhat)
    assert np.array_equal(milp.sequences, table.sequences) and np.allclose(milp.errors, table.errors)
    assert milp.method.startswith("milp")
    make = resolver_factory(p.with_(N=60), discrete)
    assert isinstance(make(10, 5), MilpResolver) and isinstance(make(30, 5), Resolver)


def test_a_sensor_line_that_leaves_no_room_is_reported_at_it(tmp_path):
    """25 measurements on 25 steps leave no room for the plant's 2 steps before the end:
    a diagnostic at the task's sensor line (exit 2), not a traceback."""
    text = EXAMPLE.read_text().replace("    measurements 2\n", "    measurements 25\n", 1)
    spec = tmp_path / "crowded.pzs"
    spec.write_text(text)
    code, out, err = run_cli("schedule", str(spec), "--task", "two")
    line = next(i for i, l in enumerate(text.splitlines(), 1) if "measurements 25" in l) - 1
    assert code == 2 and out == ""
    assert "leave no room for 25 measurement(s)" in err
    assert f"crowded.pzs:{line}:" in err  # the sensor line of task `two`

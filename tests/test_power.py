"""Power system of thesis chapter V (pzc.analysis.power): pinned numbers and physics."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pzc.analysis.power import battery, frequency, life, solar, storage

CS, CA = 1e-6, 1e-9
LOSS = 600e-9  # thesis 5.3


# --- storage.py ---------------------------------------------------------------------

def test_ideal_chargings_19_to_18_volts_is_54():
    b = storage.count_chargings(CS, CA, 19.0, 18.0)
    assert b.chargings == 54
    assert b.chargings_continuous == pytest.approx(54.09, abs=0.01)
    assert storage.ideal_chargings(CS, CA, 19.0, 18.0) == pytest.approx(54.09, abs=0.01)
    assert b.chargings_continuous == pytest.approx(storage.ideal_chargings(CS, CA, 19, 18),
                                                   rel=1e-4)


def test_chargings_with_600nJ_loss_is_about_20():
    b = storage.count_chargings(CS, CA, 19.0, 18.0, LOSS)
    assert b.chargings == 19
    assert b.chargings_continuous == pytest.approx(19.62, abs=0.01)
    assert round(b.chargings_continuous) == 20          # thesis ch. I "about 20"
    assert b.used_per_charging == pytest.approx(0.9434e-6, rel=1e-3)
    assert b.delivered_per_charging == pytest.approx(0.1716e-6, rel=1e-3)
    assert b.energy_used == pytest.approx(17.92e-6, rel=1e-3)
    assert b.energy_available == pytest.approx(18.5e-6, rel=1e-9)
    assert b.v_end >= 18.0


def test_no_stated_parameter_gives_17_chargings():
    # thesis 5.4 says 17; neither reading of the stated parameters gets there
    counts = {storage.count_chargings(CS, CA, 19, 18, e).chargings for e in (0.0, LOSS)}
    assert 17 not in counts
    assert storage.count_fixed_draw(CS, 19, 18, LOSS)[0] == 30
    # 17 whole chargings need a switching loss of roughly 0.685-0.745 uJ
    assert storage.count_chargings(CS, CA, 19, 18, 0.69e-6).chargings == 17
    assert storage.count_chargings(CS, CA, 19, 18, 0.74e-6).chargings == 17
    assert storage.count_chargings(CS, CA, 19, 18, 0.68e-6).chargings == 18
    assert storage.count_chargings(CS, CA, 19, 18, 0.75e-6).chargings == 16


def test_charge_is_conserved_in_the_sharing():
    s = storage.charge_actuator(CS, CA, 19.0)
    assert CS * s.v_after + CA * s.actuator_voltage == pytest.approx(CS * 19.0, rel=1e-12)
    assert s.actuator_voltage == pytest.approx(s.v_after, rel=1e-12)


def test_energy_is_never_created():
    for loss in (0.0, LOSS):
        b = storage.count_chargings(CS, CA, 19.0, 18.0, loss)
        for s in b.steps:
            e_drop = storage.storage_energy(CS, s.v_before) - storage.storage_energy(CS, s.v_after)
            assert e_drop == pytest.approx(s.storage_energy_used, rel=1e-9)
            assert s.delivered <= e_drop
            assert s.sharing_loss >= 0
        assert b.energy_used <= b.energy_available


def test_storage_rejects_bad_input():
    with pytest.raises(ValueError):
        storage.count_chargings(CS, CA, 18.0, 19.0)
    with pytest.raises(ValueError):
        storage.charge_actuator(CS, -1.0, 19.0)


# --- solar.py -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def fit():
    return solar.fit_to_mpps()


@pytest.fixture(scope="module")
def array(fit):
    return fit.array


def test_default_fit_reproduces_both_thesis_mpps(fit):
    assert fit.fitted == ("k_lux", "i0", "n", "rsh")
    assert {"cells", "temperature", "rs", "lux_exponent"} <= set(fit.fixed)
    assert fit.max_relative_error < 0.01
    assert fit.array.n == pytest.approx(1.075, rel=1e-3)
    assert fit.array.rsh == pytest.approx(118.5e6, rel=1e-3)
    assert fit.array.k_lux == pytest.approx(4.968e-9, rel=1e-3)


def test_ideal_diode_fit_has_ideality_125_and_reproduces_mpps():
    f = solar.fit_to_mpps(free=("k_lux", "i0", "n", "lux_exponent"))
    assert f.max_relative_error < 0.01
    assert f.array.n == pytest.approx(1.252, rel=1e-3)   # independent check: ~1.25
    assert f.array.lux_exponent == pytest.approx(1.119, rel=1e-3)
    assert math.isinf(f.array.rsh)


def test_ideal_diode_with_proportional_photocurrent_cannot_meet_both():
    f = solar.fit_to_mpps(free=("k_lux", "i0", "n"))
    assert 0.03 < f.max_relative_error < 0.05


def test_mpp_is_a_maximum_of_the_pv_curve(array):
    for lux in (100.0, 200.0, 400.0):
        c = solar.curves(array, lux, points=400)
        assert c.mpp.power >= c.power.max() * (1 - 1e-9)
        for dv in (-0.05, 0.05):
            assert array.power(c.mpp.voltage + dv, lux) < c.mpp.power


def test_current_is_monotone_and_zero_at_open_circuit(array):
    c = solar.curves(array, 200.0, points=100)
    assert np.all(np.diff(c.current) < 0)
    assert c.current[-1] == pytest.approx(0.0, abs=1e-12)
    assert array.open_circuit_voltage(200.0) == pytest.approx(21.79, abs=0.01)


def test_series_resistance_lowers_the_mpp_power(array):
    lossy = replace(array, rs=1e5)
    assert solar.mpp(lossy, 200).power < solar.mpp(array, 200).power
    # the implicit solution satisfies the diode equation
    v = 18.0
    i = lossy.current(v, 200)
    assert lossy.photocurrent(200) - lossy._diode(v + i * lossy.rs) == pytest.approx(i, rel=1e-9)


# --- frequency.py -------------------------------------------------------------------

def test_recharge_time_matches_the_integral_of_dv_dt(array):
    t = frequency.recharge_time(array, 200, CS, 18.2, 19.6)
    assert t == pytest.approx(1.751, rel=1e-3)
    # Euler integration of dV/dt = I(V)/Cs reaches 19.6 V at the same time
    v, tt, dt = 18.2, 0.0, 1e-4
    while v < 19.6:
        v += array.current(v, 200) / CS * dt
        tt += dt
    assert tt == pytest.approx(t, rel=2e-3)
    with pytest.raises(ValueError):
        frequency.recharge_time(array, 200, CS, 18.0, 22.0)


def test_solar_frequency_200_lux_window_18_2_to_19_6(array):
    w = frequency.solar_window(array, 200, 18.2, 19.6)
    assert w.chargings == 27
    assert w.frequency == pytest.approx(15.42, rel=1e-3)
    fixed = frequency.solar_window(array, 200, 18.2, 19.6, draw="fixed")
    assert fixed.chargings == 44
    assert fixed.frequency == pytest.approx(25.12, rel=1e-3)   # check ~25, thesis 24.78
    assert fixed.frequency == pytest.approx(24.78, rel=0.02)
    # energy: the harvest never exceeds the MPP power times the time
    assert w.average_power <= solar.mpp(array, 200).power


def test_frequency_curves_fig_5_6_and_5_7(array):
    dv = np.linspace(0.05, 2.0, 14)
    curve = frequency.frequency_vs_half_width(array, 200, dv)
    best_dv, best_f = curve.best()
    assert 0.05 < best_dv < 2.0            # interior maximum, as in Fig 5.6
    assert curve.frequency[0] < best_f and curve.frequency[-1] < best_f
    m = frequency.max_frequency_vs_lux(array, [100, 200, 400], dv)
    assert np.all(np.diff(m.max_frequency) > 0)   # more light, more switchings (Fig 5.7)


def test_swap_loss_lowers_the_frequency(array):
    a = frequency.solar_window(array, 200, 18.6, 19.2)
    b = frequency.solar_window(array, 200, 18.6, 19.2, swap_loss=1e-6)
    assert b.chargings < a.chargings


# --- battery.py ---------------------------------------------------------------------

def test_thesis_recharge_time_implies_385_mW():
    p = battery.implied_battery_power(0.24e-3)
    assert p == pytest.approx(0.3854, rel=1e-3)
    warnings = battery.plausibility(0.24e-3)
    assert warnings and "exceeds" in warnings[0]
    assert any("assumed" in w for w in warnings)


def test_boost_recharge_from_battery_model():
    r = battery.boost_recharge(battery.CBC050, chargings=17)
    assert r.battery_power == pytest.approx(3.61e-3, rel=1e-3)
    assert r.recharge_time == pytest.approx(25.62e-3, rel=1e-3)
    assert r.frequency == pytest.approx(663.5, rel=1e-3)
    assert r.warnings == ()
    stated = battery.boost_recharge(battery.CBC050, 17,
                                    battery_power=battery.implied_battery_power(0.24e-3))
    assert stated.recharge_time == pytest.approx(0.24e-3, rel=1e-9)
    assert stated.frequency == pytest.approx(70833, rel=1e-4)   # thesis: "over 70800 Hz"
    assert stated.warnings


def test_battery_constructors_agree():
    a = battery.MicroBattery.from_mah(3.8, 0.05, 1e3)
    b = battery.MicroBattery.from_energy_density(3.8, a.energy / 3600 / 1e-6, 1e-6, 1e3)
    assert b.capacity_c == pytest.approx(a.capacity_c, rel=1e-12)
    assert a.energy == pytest.approx(0.684, rel=1e-9)


# --- life.py ------------------------------------------------------------------------

def test_thesis_life_estimate_10mg_200Whkg():
    e = life.thesis_life_estimate()
    assert e.battery_energy == pytest.approx(7.2, rel=1e-9)
    assert e.chargings == pytest.approx(1.526e6, rel=1e-3)
    assert e.chargings > 1e6            # "over 10^6 chargings"
    assert e.steps > 3e5                # "over 300,000 steps"
    assert e.distance > 300.0           # "over 300 m"
    assert e.distance == pytest.approx(508.8, rel=1e-3)


def test_thesis_lower_bound_chain():
    # from the thesis's own 10^6 chargings, 3 per step and 1 mm per step
    e = life.life_estimate(10e-6, 200.0, energy_per_charging=1.44e-6)
    assert e.chargings == pytest.approx(1e6, rel=1e-9)
    assert e.steps == pytest.approx(333_333, rel=1e-5)
    assert e.distance == pytest.approx(333.3, rel=1e-3)


# --- plots.py -----------------------------------------------------------------------

def test_plots_are_written(tmp_path, array):
    from pzc.analysis.power import plots
    dv = np.linspace(0.1, 1.5, 6)
    files = [tmp_path / "f53.png", tmp_path / "f56.png", tmp_path / "f57.png"]
    figures = [
        plots.plot_iv_pv([solar.curves(array, x, 60) for x in (200, 400)], files[0]),
        plots.plot_frequency_vs_half_width(
            [frequency.frequency_vs_half_width(array, x, dv) for x in (200, 400)], files[1]),
        plots.plot_max_frequency_vs_lux(frequency.max_frequency_vs_lux(array, [200, 300, 400], dv), files[2]),
    ]
    assert [len(f.axes) for f in figures] == [2, 1, 1]
    for f in files:
        assert f.exists() and f.stat().st_size > 1000

"""Charge-recovery physics (thesis chapter III, eqs 3.3-3.11) of
:class:`pzc.physics.recovery.RecoveryLoop`, checked against the printed formulas, charge
conservation, an independent integration of the RLC loop, and the thesis's numbers.

The loop: C1 at voltage a, C2 at voltage b, joined by L, R and a diode of drop V_D. With
the current i flowing from C1 to C2,

    a' = -i / C1,   b' = i / C2,   L i' = a - b - V_D - R i,

so d = a - b obeys d' = -i / Ceq and L d'' + R d' + d / Ceq = V_D / Ceq with the series
capacitance Ceq = C1·C2 / (C1 + C2); for C1 = C2 = C that is eq 3.3/3.4 with Ceq = C/2
(the printed right-hand side of eq 3.4, V_D / C, would put the rest point at V_D / 2;
eqs 3.5-3.6 use V_D, which is what V_D / Ceq gives). The diode blocks when i first
returns to zero.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import pzc.pipeline as api
from pzc.task.automaton import level_voltages
from pzc.task.from_circuit import mode_task
from pzc.physics.recovery import NotUnderdamped, RecoveryLoop, fixed_levels
from tests.mode_tasks import TABLE_32, TABLE_32_LEAKY, seven_mode_task


def series(c1, c2):
    return c1 * c2 / (c1 + c2)


def r_critical(L, c1, c2):
    """R² = 4 L / Ceq: the loop stops ringing."""
    return 2.0 * math.sqrt(L / series(c1, c2))


def r_for_mu(mu, L, c1, c2):
    """The resistance giving recovery factor mu: with x = α, (xπ/ln μ)² + x² = 1/(L·Ceq)."""
    w0sq = 1.0 / (L * series(c1, c2))
    alpha = math.sqrt(w0sq / (1.0 + math.pi**2 / math.log(mu) ** 2))
    return 2.0 * L * alpha


def integrate(L, R, c1, c2, vd, a0, b0):
    """(a, b) when the loop current first returns to zero, by integrating the circuit in
    scaled time τ = t / sqrt(L·Ceq) and current I = i·sqrt(L/Ceq) (in volts)."""
    ceq = series(c1, c2)
    z = R * math.sqrt(ceq / L)

    def rhs(_, y):
        a, b, current = y
        return [-current * ceq / c1, current * ceq / c2, a - b - vd - z * current]

    def stops(_, y):
        return y[2]

    stops.terminal, stops.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 20.0), [a0, b0, 0.0], method="DOP853", events=stops,
                    rtol=1e-12, atol=1e-12, max_step=0.05)
    assert sol.status == 1 and len(sol.t_events[0]) == 1, "the current never returned to zero"
    a, b, _ = sol.y_events[0][0]
    return float(a), float(b), float(sol.t_events[0][0]) * math.sqrt(L * ceq)


# ---- μ and the printed formulas ----------------------------------------------------------


@pytest.mark.parametrize("L,R,c1,c2", [(1e-6, 20.0, 1e-9, 1e-9), (200e-9, 2.0, 1e-9, 1e-9),
                                       (1e-3, 354.3, 1.53e-9, 1e-9), (4e-3, 50.0, 1e-9, 3.1e-9)])
def test_mu_from_the_series_capacitance(L, R, c1, c2):
    loop = RecoveryLoop(L, R, c1, c2)
    ceq = series(c1, c2)
    alpha, beta = R / (2 * L), math.sqrt(1 / (L * ceq) - (R / (2 * L)) ** 2)
    assert loop.series_capacitance == pytest.approx(ceq, rel=1e-15)
    assert (loop.alpha, loop.beta) == (pytest.approx(alpha, rel=1e-14), pytest.approx(beta, rel=1e-14))
    assert loop.mu == pytest.approx(math.exp(-alpha * math.pi / beta), rel=1e-14)
    assert loop.transfer_time == pytest.approx(math.pi / beta, rel=1e-14)
    # the loop is symmetric: the direction of the exchange does not change μ
    assert RecoveryLoop(L, R, c2, c1).mu == pytest.approx(loop.mu, rel=1e-14)
    if c1 == c2:  # the thesis's β = sqrt(8L/C - R²) / (2L) below eq 3.5
        assert loop.beta == pytest.approx(math.sqrt(8 * L / c1 - R**2) / (2 * L), rel=1e-12)


def test_r_for_mu_inverts_mu():
    for mu in (0.1, 0.3, 0.646, 0.9, 0.99):
        assert RecoveryLoop(1e-3, r_for_mu(mu, 1e-3, 1.53e-9, 1e-9), 1.53e-9, 1e-9).mu == \
            pytest.approx(mu, rel=1e-12)


@pytest.mark.parametrize("L,R", [(1e-6, 20.0), (200e-9, 2.0), (1e-3, 300.0)])
def test_equal_capacitances_no_diode_are_eqs_3_10_3_11(L, R):
    loop = RecoveryLoop(L, R, 1e-9, 1e-9)
    mu = loop.mu
    A, b = loop.affine()
    np.testing.assert_allclose(A, [[(1 - mu) / 2, (1 + mu) / 2], [(1 + mu) / 2, (1 - mu) / 2]],
                               rtol=0, atol=1e-15)
    assert b.tolist() == [0.0, 0.0]


@pytest.mark.parametrize("vd", [0.3, 0.7])
def test_equal_capacitances_with_a_diode_drop_are_eqs_3_8_3_9(vd):
    loop = RecoveryLoop(1e-6, 20.0, 1e-9, 1e-9, diode_drop=vd)
    mu = loop.mu
    A, b = loop.affine()
    np.testing.assert_allclose(A, [[(1 - mu) / 2, (1 + mu) / 2], [(1 + mu) / 2, (1 - mu) / 2]],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(b, [vd * (1 + mu) / 2, -vd * (1 + mu) / 2], rtol=0, atol=1e-15)
    for v10, v20 in [(20.0, 0.0), (15.0, 4.0), (9.6, 8.0)]:
        v11 = vd * (1 + mu) / 2 + v10 * (1 - mu) / 2 + v20 * (1 + mu) / 2  # eq 3.8
        v21 = -vd * (1 + mu) / 2 + v10 * (1 + mu) / 2 + v20 * (1 - mu) / 2  # eq 3.9
        assert loop.exchange(v10, v20) == (pytest.approx(v11, abs=1e-12), pytest.approx(v21, abs=1e-12))
        # eq 3.6: the differential voltage at the overshoot
        a1, b1 = loop.exchange(v10, v20)
        assert a1 - b1 == pytest.approx(vd - (v10 - v20 - vd) * mu, abs=1e-12)


def test_no_current_below_the_diode_drop():
    loop = RecoveryLoop(1e-6, 20.0, 1e-9, 2e-9, diode_drop=0.7)
    assert loop.exchange(5.0, 4.5) == (5.0, 4.5) and loop.exchange(3.0, 8.0) == (3.0, 8.0)


# ---- charge conservation and the ODE ------------------------------------------------------

CAPS = st.floats(0.2e-9, 5e-9)
VOLTS = st.floats(-20.0, 20.0)


def underdamped_loop(c1, c2, L, r_frac, vd=0.0):
    return RecoveryLoop(L, r_frac * r_critical(L, c1, c2), c1, c2, vd)


@settings(max_examples=200, deadline=None)
@given(c1=CAPS, c2=CAPS, a=VOLTS, b=VOLTS, L=st.floats(50e-9, 5e-3), r_frac=st.floats(0.0, 0.99),
       vd=st.sampled_from([0.0, 0.3, 0.7]))
def test_every_exchange_conserves_charge(c1, c2, a, b, L, r_frac, vd):
    loop = underdamped_loop(c1, c2, L, r_frac, vd)
    a1, b1 = loop.exchange(a, b)
    scale = (c1 + c2) * 20.0
    assert c1 * a1 + c2 * b1 == pytest.approx(c1 * a + c2 * b, abs=1e-13 * scale)
    A, off = loop.affine()  # the affine map itself, whatever the diode would allow
    a2, b2 = A @ np.array([a, b]) + off
    assert c1 * a2 + c2 * b2 == pytest.approx(c1 * a + c2 * b, abs=1e-13 * scale)
    # eq 3.6 generalised: d1 = V_D (1 + μ) - μ d0
    assert a2 - b2 == pytest.approx(vd * (1 + loop.mu) - loop.mu * (a - b), abs=1e-12 * 40)


@settings(max_examples=40, deadline=None)
@given(c1=CAPS, c2=CAPS, L=st.floats(50e-9, 5e-3), r_frac=st.floats(0.0, 0.95),
       vd=st.sampled_from([0.0, 0.3, 0.7]), a=st.floats(1.0, 20.0), b=st.floats(-20.0, 20.0))
def test_exchange_equals_integrating_the_rlc_loop(c1, c2, L, r_frac, vd, a, b):
    b = min(b, a - vd - 0.5)  # the diode conducts from C1 to C2
    loop = underdamped_loop(c1, c2, L, r_frac, vd)
    a_ode, b_ode, t_ode = integrate(L, loop.resistance, c1, c2, vd, a, b)
    a1, b1 = loop.exchange(a, b)
    assert abs(a1 - a_ode) < 1e-6 and abs(b1 - b_ode) < 1e-6
    assert t_ode == pytest.approx(loop.transfer_time, rel=1e-6)


def test_integration_of_the_thesis_figure_3_2_loop():
    """Fig 3.2: L = 1 µH, R = 20 Ω, C = 1 nF, ideal diode, from 20 V into an empty storage."""
    loop = RecoveryLoop(1e-6, 20.0, 1e-9, 1e-9)
    a, b, t = integrate(1e-6, 20.0, 1e-9, 1e-9, 0.0, 20.0, 0.0)
    assert loop.exchange(20.0, 0.0) == (pytest.approx(a, abs=1e-6), pytest.approx(b, abs=1e-6))
    assert t == pytest.approx(loop.transfer_time, rel=1e-6) and 72e-9 < t < 72.1e-9


def test_not_underdamped_at_and_above_the_critical_resistance():
    L, c1, c2 = 200e-9, 1e-9, 1e-9
    rc = r_critical(L, c1, c2)
    assert rc == pytest.approx(40.0)
    assert 0 < RecoveryLoop(L, rc * 0.999, c1, c2).mu < 1e-20
    for r in (rc * (1 + 1e-9), rc * 1.5, 1e3):
        loop = RecoveryLoop(L, r, c1, c2)
        for attr in ("beta", "mu", "transfer_time"):
            with pytest.raises(NotUnderdamped, match="not underdamped"):
                getattr(loop, attr)
        with pytest.raises(NotUnderdamped):
            loop.affine()
        with pytest.raises(NotUnderdamped):
            loop.exchange(20.0, 0.0)


@settings(max_examples=100, deadline=None)
@given(c1=CAPS, c2=CAPS, L=st.floats(50e-9, 5e-3), over=st.floats(1.0, 100.0))
def test_not_underdamped_whenever_r_squared_reaches_4l_over_ceq(c1, c2, L, over):
    r = r_critical(L, c1, c2) * over * (1 + 1e-12)
    assert r**2 >= 4 * L / series(c1, c2)
    with pytest.raises(NotUnderdamped):
        RecoveryLoop(L, r, c1, c2).mu


# ---- the thesis's levels ----------------------------------------------------------------


def test_case_1_levels_with_unequal_capacitances_reproduce_7_and_15_4_volts():
    """3.3.2: actuator 1.53 nF, storage 1 nF, L = 1 mH, R = 354.3 Ω (μ = 0.646)."""
    loop = RecoveryLoop(1e-3, 354.3, 1.53e-9, 1e-9)
    assert loop.mu == pytest.approx(0.646, abs=5e-4)
    assert r_for_mu(0.646, 1e-3, 1.53e-9, 1e-9) == pytest.approx(354.3, abs=0.05)
    levels = fixed_levels(loop, 20.0)
    (u1, s1), (u2, s2) = levels["transfer"], levels["return"]
    assert (round(u1, 2), round(u2, 2)) == (6.99, 15.39)
    assert (round(u1, 1), round(u2, 1)) == (7.0, 15.4)  # as printed
    assert 1.53 * 20 == pytest.approx(1.53 * u1 + 1.0 * s1) == pytest.approx(1.53 * u2 + 1.0 * s2)
    # the same numbers through the language: examples/recovery_macro.pzs, circuit `computed`
    spec = api.load("examples/recovery_macro.pzs")
    volts = level_voltages(spec.circuits["computed"], spec.actuators["bimorph_fitted"].electrical.capacitance)
    assert volts["i1"] == (pytest.approx(u1, abs=1e-12), pytest.approx(s1, abs=1e-12))
    assert volts["i2"] == (pytest.approx(u2, abs=1e-12), pytest.approx(s2, abs=1e-12))
    task = api.build(spec, "computed").switched
    assert dict(zip(task.mode_names, np.round(task.mode_values()[:, 0], 2))) == {"off": 0, "on": 20, "i1": 6.99, "i2": 15.39}


def test_case_1_levels_with_equal_capacitances_cannot_give_7_and_15_4_volts():
    """Eqs 3.10-3.11: i1 = 10 (1 - μ), i2 = 10 (1 + μ²); 7 V fixes μ = 0.3 and then i2 is 10.9 V."""
    L, C = 1e-3, 1e-9
    mu = 1 - 7.0 / 10.0  # from i1 = 7 V
    loop = RecoveryLoop(L, r_for_mu(mu, L, C, C), C, C)
    levels = fixed_levels(loop, 20.0)
    assert levels["transfer"][0] == pytest.approx(7.0, abs=1e-9)
    assert levels["return"][0] == pytest.approx(10 * (1 + mu**2), abs=1e-9) == pytest.approx(10.9)
    assert abs(levels["return"][0] - 15.4) > 4.0
    # and no μ in (0, 1) comes within 1.9 V of both printed levels
    worst = []
    for m in np.linspace(0.01, 0.99, 99):
        lv = fixed_levels(RecoveryLoop(L, r_for_mu(m, L, C, C), C, C), 20.0)
        assert lv["transfer"][0] == pytest.approx(10 * (1 - m), abs=1e-9)
        assert lv["return"][0] == pytest.approx(10 * (1 + m**2), abs=1e-9)
        worst.append(max(abs(lv["transfer"][0] - 7.0), abs(lv["return"][0] - 15.4)))
    assert min(worst) > 1.9


def test_section_3_3_4_storage_voltage_after_three_transfers():
    """L = 200 nH, R = 2 Ω, C = 1 nF: w1 then three exchanges leave us = 10 (1 + μ³)."""
    loop = RecoveryLoop(200e-9, 2.0, 1e-9, 1e-9)
    mu = loop.mu
    assert 10 * (1 + mu**3) == pytest.approx(16.2386, abs=5e-5)
    u, s = 20.0, 0.0
    for _ in range(3):  # back and forth: u -> us, us -> u, u -> us
        u, s = loop.exchange(u, s) if u >= s else loop.exchange(s, u)[::-1]
    assert s == pytest.approx(10 * (1 + mu**3), abs=1e-12) and u == pytest.approx(10 * (1 - mu**3), abs=1e-12)
    ideal = seven_mode_task()
    c = ideal.run([ideal.mode_index(m) for m in ("w1", "w3", "w3", "w3")])
    assert c[-1, 1] == pytest.approx(16.2386, abs=5e-5)
    # Table 3.2's 3 GΩ leakage: u floats after each exchange and keeps exp(-Ts/RC) of
    # its voltage per sample, which costs us half a millivolt (the thesis's 16.24 V)
    d = math.exp(-1e-4 / (3e9 * 1e-9))
    u, s = 20.0, 0.0
    for _ in range(3):
        u, s = loop.exchange(u, s) if u >= s else loop.exchange(s, u)[::-1]
        u *= d
    task = seven_mode_task(actuator=TABLE_32_LEAKY)
    c = task.run([task.mode_index(m) for m in ("w1", "w3", "w3", "w3")])
    assert c[-1].tolist() == pytest.approx([u, s], abs=1e-12)
    assert c[-1, 1] == pytest.approx(16.23806, abs=5e-6)


# ---- the spec-built automaton of section 3.3.4 -------------------------------------------


@pytest.mark.parametrize("name, actuator", [("dynamic", TABLE_32), ("dynamic_leaky", TABLE_32_LEAKY)])
def test_recovery_dynamic_example_equals_the_python_seven_mode_task(name, actuator):
    """The compiler's maps equal the hand-written w1..w7, with the leakage written out
    mode by mode in tests/mode_tasks.py (decay of the floating u, hold cost on supply)."""
    spec = api.load("examples/recovery_dynamic.pzs")
    built = mode_task(spec, spec.tasks[name])
    ref = seven_mode_task(actuator=actuator)
    assert built.node_names == ref.node_names == ("u", "us")
    np.testing.assert_allclose(built.capacitances, ref.capacitances, rtol=1e-15)
    assert (built.supply, built.initial_mode, built.steps) == (ref.supply, ref.initial_mode, ref.steps)
    assert built.Ts == pytest.approx(ref.Ts, rel=1e-15) and built.c0.tolist() == ref.c0.tolist()
    assert (built.objective, built.sense, built.objective_node) == (ref.objective, ref.sense, ref.objective_node)
    assert (built.energy_convention, built.charge_limit) == (ref.energy_convention, ref.charge_limit)
    assert [m.name for m in built.modes] == [m.name for m in ref.modes]
    for got, want in zip(built.modes, ref.modes):
        assert got.kind == want.kind, got.name
        assert got.supplied == want.supplied, got.name
        assert got.hold_J == pytest.approx(want.hold_J, rel=1e-15), got.name
        np.testing.assert_allclose(got.A, want.A, rtol=0, atol=1e-15, err_msg=got.name)
        np.testing.assert_allclose(got.b, want.b, rtol=0, atol=1e-15, err_msg=got.name)
        assert got.G.shape[0] == want.G.shape[0] == 0, got.name  # no diode drop: no guard
    assert {(a, b) for a in built.graph for b in built.graph[a]} == {(a, b) for a in ref.graph for b in ref.graph[a]}
    load, want = built.loads[0], ref.loads[0]
    assert (load.node, load.capacitance, load.leakage) == (want.node, want.capacitance, want.leakage)
    np.testing.assert_allclose(load.plant.A, want.plant.A, rtol=1e-12)
    assert [(r.signal, r.target, r.tolerance) for r in load.final] == \
        [(r.signal, pytest.approx(r.target), pytest.approx(r.tolerance)) for r in want.final]

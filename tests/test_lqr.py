"""LQR tracking with integrator (thesis 2.4, eq 2.12) and the shared energy measures."""
import json
from dataclasses import replace

import networkx as nx
import numpy as np
import pytest
from scipy.signal import cont2discrete

from pzc.analysis import lqr
from pzc.task.from_levels import level_mode
from pzc.task.plant import DiscretePlant, FinalRow
from pzc.task.switched import Load, SwitchedTask

# Thesis Table 2.1, simulation system
Jm, b, k, G = 1.4e-12, 3.4e-11, 3.2e-6, 8e-8
C, R, Vs, Ts, N = 1e-9, 3e9, 20.0, 1e-4, 20


def onoff_graph(C=C, R=R, Vs=Vs, Ts=Ts):
    g = nx.DiGraph(name="onoff", initial="off", supply=Vs)
    for name, v in (("off", 0.0), ("on", Vs)):
        g.add_node(name, voltage=v, hold_J=0.0 if R is None else v**2 / R * Ts)
        g.add_edge(name, name, kind="hold", energy_J=0.0, charges=0, switch=0)
    g.add_edge("off", "on", kind="charge", energy_J=C * Vs * Vs, charges=1, switch=1)
    g.add_edge("on", "off", kind="drain", energy_J=0.0, charges=0, switch=1)
    return g


def table21_task(leakage=R, A=None, B=None):
    Ac = np.array([[0.0, 1.0], [-k / Jm, -b / Jm]])
    Bc = np.array([[0.0], [G / Jm]])
    Ad, Bd, *_ = cont2discrete((Ac, Bc, np.eye(2), np.zeros((2, 1))), Ts, method="zoh")
    plant = DiscretePlant(A=Ad if A is None else A, B=Bd[:, 0] if B is None else B, Ts=Ts,
                          S=np.eye(2), signal_names=("theta", "omega"),
                          signal_units=("rad", "rad/s"), Ac=Ac, Bc=Bc[:, 0])
    graph = onoff_graph(R=leakage)
    modes = tuple(level_mode(lv, graph.nodes[lv]["voltage"], graph.nodes[lv]["hold_J"])
                  for lv in ("off", "on"))
    leg = Load("leg", plant, 0, np.zeros(2), (FinalRow(0, 0.3, 0.03), FinalRow(1, 0.0, 50.0)),
               C, leakage)
    return SwitchedTask(
        name="step", node_names=("u",), capacitances=np.array([C]), supply=Vs, modes=modes,
        graph=graph, initial_mode="off", c0=np.zeros(1), loads=(leg,), steps=N, Ts=Ts,
        objective="energy", circuit="onoff")


def with_leg(task, **changes):
    """The task with its actuator's load changed (plant, final rows, capacitance)."""
    return replace(task, loads=(replace(task.loads[0], **changes),))


def voltages(task):
    return task.mode_values()[:, 0]


@pytest.fixture(scope="module")
def task():
    return table21_task()


@pytest.fixture(scope="module")
def study(task):
    return lqr.lqr_sweep(task, lqr.default_r_values(task))


# ------------------------------------------------------------------ energy measures
def test_energy_measures_known_sequence():
    u = [0, 20, 20, 0, 20]
    e = lqr.energy_measures(u, C=1e-9, R=None, Vs=20, Ts=Ts)
    assert e["supply_J"] == pytest.approx(2 * 1e-9 * 400)  # two chargings 0 -> 20 V
    assert e["thesis_eq2_5_J"] == pytest.approx(1e-9 * 400 * 3)  # three changes
    # u(k-1)·du(k): only the fall 20 -> 0 has a nonzero voltage before the step
    assert e["half_CuDu_J"] == pytest.approx(0.5 * 1e-9 * 400)
    assert e["hold_J"] == 0.0
    assert e["total_J"] == e["supply_J"]
    # returning to rest after the horizon is a fourth change for eq 2.5, free for the supply
    e0 = lqr.energy_measures(u, C=1e-9, R=None, Vs=20, Ts=Ts, u_end=0.0)
    assert e0["thesis_eq2_5_J"] == pytest.approx(1e-9 * 400 * 4)
    assert e0["supply_J"] == pytest.approx(8e-7)


def test_energy_measures_hold_and_u_prev():
    e = lqr.energy_measures([20, 20, 0], C=1e-9, R=3e9, Vs=20, Ts=1e-4)
    assert e["hold_J"] == pytest.approx(2 * 400 / 3e9 * 1e-4)  # eq 2.6
    assert e["total_J"] == pytest.approx(e["supply_J"] + e["hold_J"])
    # starting already charged: no charging at all
    e = lqr.energy_measures([20, 20, 0], C=1e-9, R=None, Vs=20, Ts=1e-4, u_prev=20)
    assert e["supply_J"] == 0.0


def test_supply_measure_matches_automaton_energy(task):
    levels = np.array([1, 1, 0, 0, 1, 0, 1, 1] + [0] * 12)
    volts = voltages(task)[levels]
    e = lqr.energy_measures(volts, C, R, Vs, Ts)
    assert e["total_J"] == pytest.approx(lqr.automaton_energy(task, levels), rel=1e-12)


# ------------------------------------------------------------------ design
def test_indefinite_term_identity():
    """Σ u Δu = ½(u_n² - u_0²) - ½ ΣΔu²: the eq 2.12 term is a boundary term minus squares."""
    rng = np.random.default_rng(1)
    u = rng.normal(size=30)
    du = np.diff(u)
    assert np.sum(u[:-1] * du) == pytest.approx(0.5 * (u[-1] ** 2 - u[0] ** 2) - 0.5 * np.sum(du**2))


def test_reference_equilibrium(task):
    x_ref, u_ref, g = lqr.reference(task)
    A, B = task.loads[0].plant.A, task.loads[0].plant.B
    assert np.allclose(A @ x_ref + B * u_ref, x_ref)
    assert x_ref[0] == pytest.approx(0.3)
    assert g == pytest.approx(G / k, rel=1e-9)  # static gain of eq 2.1
    assert u_ref == pytest.approx(0.3 * k / G)  # 12 V


def test_pole_at_one_is_rejected(task):
    bad = with_leg(task, plant=replace(task.loads[0].plant, A=np.array([[1.0, Ts], [0.0, 0.9]])))
    with pytest.raises(ValueError, match="pole at z = 1"):
        lqr.lqr_response(bad, 1.0)


def test_missing_final_or_capacitance_is_a_clear_error(task):
    with pytest.raises(ValueError, match="final"):
        lqr.lqr_gain(with_leg(task, final=()), 1.0)
    with pytest.raises(ValueError, match="capacitance"):
        lqr.lqr_gain(with_leg(task, capacitance=None), 1.0)
    with pytest.raises(ValueError, match="positive"):
        lqr.lqr_gain(task, -1.0)


def riccati_iteration(A, B, Q, Rw, tol=1e-14, max_iter=500_000):
    """Finite-horizon backward Riccati recursion from P = Q, run until it stops changing."""
    P = Q.copy()
    for _ in range(max_iter):
        BtP = B.T @ P
        P_new = Q + A.T @ P @ A - A.T @ P @ B @ np.linalg.solve(Rw + BtP @ B, BtP @ A)
        if np.max(np.abs(P_new - P)) <= tol * np.max(np.abs(P_new)):
            P = P_new
            break
        P = P_new
    else:
        raise AssertionError("Riccati iteration did not converge")
    return np.linalg.solve(Rw + B.T @ P @ B, B.T @ P @ A).ravel()


@pytest.mark.parametrize("rel", [1e-2, 1.0, 1e2, 1e4])
@pytest.mark.parametrize("leak", [R, None])
def test_gain_matches_riccati_iteration(rel, leak):
    task = table21_task(leakage=leak)
    r = rel * lqr.natural_r(task)
    Aa, Ba = lqr.augmented(task)
    Q, Rw = lqr.lqr_weights(task, r)
    # hand-built weights, independent of the module's assembly
    q_u = 0.0 if leak is None else r * Ts / leak
    assert np.allclose(Q, np.diag([Ts, 0.0, q_u]))
    assert Rw[0, 0] == pytest.approx(r * C / 2)
    K_iter = riccati_iteration(Aa, Ba, np.diag([Ts, 0.0, q_u]), np.array([[r * C / 2]]))
    assert np.allclose(lqr.lqr_gain(task, r), K_iter, rtol=1e-6, atol=1e-9 * np.abs(K_iter).max())


def test_augmented_structure(task):
    Aa, Ba = lqr.augmented(task)
    assert np.allclose(Aa[:2, :2], task.loads[0].plant.A)
    assert np.allclose(Aa[:2, 2], task.loads[0].plant.B)
    assert np.allclose(Aa[2], [0, 0, 1])
    assert np.allclose(Ba.ravel(), [0, 0, 1])


# ------------------------------------------------------------------ closed loop
def test_closed_loop_stable_for_every_r(study, task):
    assert len(study.rows) >= 8
    for res in study.rows:
        Aa, Ba = lqr.augmented(task)
        rho = np.max(np.abs(np.linalg.eigvals(Aa - Ba @ res.K[None, :])))
        assert rho < 1.0
        assert res.spectral_radius == pytest.approx(rho)
    # without leakage as well
    t0 = table21_task(leakage=None)
    for r in lqr.default_r_values(t0):
        assert lqr.lqr_response(t0, r).spectral_radius < 1.0


def test_small_r_tracks_large_r_does_not(study):
    cheap, expensive = study.rows[0], study.rows[-1]
    assert abs(cheap.final_error["theta"]) < 0.01
    assert abs(cheap.final_error["theta"]) < 0.05 * abs(expensive.final_error["theta"])
    assert abs(expensive.final_error["theta"]) > 0.1  # far from 0.3 rad after 20 steps


def test_integrator_removes_steady_state_error(task):
    res = lqr.lqr_response(task, lqr.natural_r(task), steps=2000)
    assert res.final["theta"] == pytest.approx(0.3, abs=1e-6)
    assert res.u[-1] == pytest.approx(res.u_ref, rel=1e-5)
    assert res.states.shape == (2001, 2) and res.u.shape == (2000,)


def test_trajectory_consistent_with_plant(study, task):
    res = study.rows[3]
    assert res.u[0] == 0.0
    assert np.allclose(res.states, lqr.simulate_inputs(task, res.u))
    assert np.allclose(np.diff(res.u), res.du[:-1])
    assert res.energies == lqr.energy_measures(res.u, C, R, Vs, Ts)


def test_supply_energy_decreases_with_r(study):
    supply = np.array([res.energies["supply_J"] for res in study.rows])
    eq25 = np.array([res.energies["thesis_eq2_5_J"] for res in study.rows])
    peak = np.array([res.peak_u for res in study.rows])
    assert np.all(np.diff(supply) <= 1e-12 * supply[0])
    assert np.all(np.diff(eq25) <= 1e-12 * eq25[0])
    assert supply[0] > 10 * supply[-1]
    assert peak[0] > Vs > peak[-1]  # cheap LQR needs more than the supply, expensive far less


def test_clipping_keeps_voltage_in_supply_range(task):
    r = 1e-2 * lqr.natural_r(task)
    free = lqr.lqr_response(task, r)
    clipped = lqr.lqr_response(task, r, clip=True)
    assert free.peak_u > Vs
    assert clipped.u.min() >= 0.0 and clipped.peak_u <= Vs
    assert clipped.clipped


def test_sweep_table_with_onoff_row(task):
    # a feasible on-off sequence for the task box, found by brute force over 12-step prefixes
    Phi = task.input_map(task.loads[0]) * Vs
    best = None
    for m in range(1 << 12):
        lv = np.array([(m >> i) & 1 for i in range(12)] + [0] * 8)
        fin = Phi @ lv
        if abs(fin[0] - 0.3) <= 0.03 and abs(fin[1]) <= 50.0:
            cost = lqr.automaton_energy(task, lv)
            if best is None or cost < best[0]:
                best = (cost, lv)
    assert best is not None
    study = lqr.lqr_sweep(task, lqr.default_r_values(task), onoff_levels=best[1])
    rows = study.table()
    assert len(rows) == len(study.rows) + 1
    onoff = rows[-1]
    assert onoff["controller"] == "on-off"
    assert onoff["automaton_J"] == pytest.approx(onoff["total_J"], rel=1e-12)
    assert abs(onoff["final_error_theta"]) <= 0.03 + 1e-12
    lqr_rows = rows[:-1]
    assert [r["r"] for r in lqr_rows] == pytest.approx(list(lqr.default_r_values(task)))
    for key in ("supply_J", "thesis_eq2_5_J", "half_CuDu_J", "hold_J", "total_J",
                "final_error_theta", "final_error_omega", "peak_u_V"):
        assert all(key in r for r in rows)
    json.dumps(rows)  # plain types only


def test_large_r_limit_with_and_without_leakage():
    """Q_u/R_du = 2Ts/(RC) is r-independent: with leakage the gain on u tends to the
    scalar LQR of u alone (energies level off); without leakage it tends to zero."""
    t = table21_task()
    r0 = lqr.natural_r(t)
    eps = 2 * Ts / (R * C)
    p = (eps + np.sqrt(eps**2 + 4 * eps)) / 2  # scalar DARE of u(k+1) = u(k) + du, per R_du
    K_big = lqr.lqr_gain(t, 1e10 * r0)
    assert K_big[2] == pytest.approx(p / (1 + p), rel=1e-3)
    e6 = lqr.lqr_response(t, 1e6 * r0).energies["supply_J"]
    e10 = lqr.lqr_response(t, 1e10 * r0).energies["supply_J"]
    assert e10 == pytest.approx(e6, rel=0.02)
    t0 = table21_task(leakage=None)
    s6 = lqr.lqr_response(t0, 1e6 * r0).energies["supply_J"]
    s10 = lqr.lqr_response(t0, 1e10 * r0).energies["supply_J"]
    assert s10 < 0.02 * s6

"""The chapter-III examples (thesis 3.3.2, 3.3.3, 3.3.4, 3.3.6) give the numbers their
comments state, and every optimum is cross-checked: by a second back end, by the exact
mode DP, or by a replay written here from the circuit equations (eqs 3.6-3.11 and
3.16-3.17) and a ZOH of the actuator model, independent of pzc's own check.

Energies follow the convention each task declares: eq 3.12 (C·Δ(u²), ``quadratic``)
or the energy drawn from a constant-voltage supply (C·Vs·Δu, ``drawn``)."""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import pzc
from pzc.check import check as check_sequence, sequence_cost
from pzc.solvers import SolveOptions, get_backend

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
C, VS = 1e-9, 20.0
CU2 = C * VS**2  # one charging of 1 nF from 0 to 20 V: 400 nJ in both conventions


def spec(name: str):
    return pzc.load(EXAMPLES / f"{name}.pzs")


def mu(L: float, R: float, C1: float, C2: float) -> float:
    """Recovery factor of one resonant half period, eq 3.6, with the series capacitance."""
    ceq = C1 * C2 / (C1 + C2)
    alpha = R / (2 * L)
    beta = math.sqrt(1 / (L * ceq) - alpha**2)
    return math.exp(-alpha * math.pi / beta)


MU_200NH = mu(200e-9, 2.0, C, C)  # section 3.4 chip inductor, Table 3.2 diode resistance


def milp_available(backend: str) -> bool:
    return get_backend(backend).available()


# ------------------------------------------------------ independent replay (Case 2)

def replay(sequence, m: float, c0=(0.0, 0.0), convention="quadratic"):
    """Node voltages (N rows of u, us), supply energy and closings of switch 1 of a
    sequence over the thesis's w1..w7 with equal capacitances, from the circuit rules
    alone: w3 keeps u + us and turns u - us into -mu (u - us)."""
    u, us = c0
    rows, energy, closings, prev = [], 0.0, 0, "w2"
    for w in sequence:
        if w in ("w1", "w6"):
            energy += C * (VS**2 - u**2) if convention == "quadratic" else C * VS * (VS - u)
            closings += prev not in ("w1", "w6")
            u, us = VS, (0.0 if w == "w1" else us)
        elif w == "w2":
            u, us = 0.0, 0.0
        elif w == "w3":
            s, d = u + us, -m * (u - us)
            u, us = (s + d) / 2, (s - d) / 2
        elif w == "w4":
            us = 0.0
        elif w == "w7":
            u = 0.0
        else:
            assert w == "w5", w
        rows.append((u, us))
        prev = w
    return np.array(rows), energy, closings


def leg_zoh(Ts: float = 1e-4):
    """ZOH of J θ'' + b θ' + k θ = G u for the Table 3.2 micro-actuator."""
    J, b, k, G = 1.4e-12, 2.7e-10, 4.4e-6, 2.8e-8
    M = np.zeros((3, 3))
    M[:2, :2] = [[0.0, 1.0], [-k / J, -b / J]]
    M[1, 2] = G / J
    E = expm(M * Ts)
    return E[:2, :2], E[:2, 2]


def final_state(volts, x0=(0.0, 0.0), Ts: float = 1e-4):
    A, B = leg_zoh(Ts)
    x = np.array(x0, float)
    for v in volts:
        x = A @ x + B * v
    return x


def assert_replayed(result, c0=(0.0, 0.0), loads=((0, (0.0, 0.0)),)):
    """The reported node voltages, energy, chargings and final states follow from the
    reported mode sequence by the replay above."""
    rows, energy, closings = replay(result.sequence, MU_200NH, c0, result.energy_convention)
    assert np.allclose(result.circuit_V, rows, atol=1e-9)
    assert result.energy_J == pytest.approx(energy, rel=1e-9)
    assert result.charges == closings
    for node, x0 in loads:
        x = final_state(rows[:, node], x0)
        prefix = "" if node == 0 else "leg2."
        assert result.final[prefix + "theta"] == pytest.approx(x[0], abs=1e-7)
        assert result.final[prefix + "omega"] == pytest.approx(x[1], abs=1e-4)
        for i, signal in enumerate(("theta", "omega")):
            lo, hi = result.targets[prefix + signal]
            assert lo - 1e-9 <= x[i] <= hi + 1e-9, (prefix + signal, x[i], lo, hi)


def assert_derived_bounds(result):
    """The MILP was lowered with bounds derived over the automaton, inside [0, Vs]."""
    assert result.bounds["source"] == "derived"
    assert set(result.bounds["nodes"]) == {"u", "us"}
    for node in result.bounds["nodes"].values():
        lo, hi = node["widest"]
        assert -1e-9 <= lo <= hi <= VS + 1e-9


# ------------------------------------------------------------- 3.3.2 macro bimorph

def test_macro_measured_levels_one_charging_and_enumeration_agrees():
    s = spec("recovery_macro")
    r = pzc.compile(s, task="measured")
    assert r.status == "optimal" and r.checked and r.energy_convention == "quadratic"
    assert r.charges == 1 and r.energy_J == pytest.approx(CU2, rel=1e-9)  # eq 3.12
    assert r.final_inside == {"y": True, "ydot": True}
    assert 1.49 <= r.final["y"] <= 1.51 and abs(r.final["ydot"]) <= 10
    # With one charging from off a sequence has at most 5 runs (off on i1 i2 off); all of
    # them were enumerated: exactly these two tie at 400 nJ, both use the recovery levels.
    ties = [["off"] * 10 + ["on"] * 2 + ["i1"] * 4 + ["i2"] + ["off"] * 3,
            ["off"] * 6 + ["on"] + ["i1"] * 10 + ["i2"] * 2 + ["off"]]
    assert r.sequence in ties
    exact = pzc.compile(s, task="measured", backend="enumerate")  # Case 1: exact
    assert exact.status == "optimal" and exact.checked and exact.sequence in ties
    assert (exact.objective, exact.charges) == (pytest.approx(r.objective, rel=1e-9), 1)


def test_macro_thesis_two_charging_sequence_is_legal_but_dearer():
    """The thesis's reading, "charged twice, once from 0 to 20 V and a second time from
    15.4 to 20 V" (0.2814 µJ = ½·C·Δ(u²)), as sequences off* on+ i1+ i2+ on+ (off|i1)*:
    such sequences exist and meet the box, and pzc's one-charging optimum is cheaper."""
    s = spec("recovery_macro")
    d = pzc.build(s, "measured").switched
    leg = d.actuators[0]
    N, pos, V = d.steps, {n: i for i, n in enumerate(d.mode_names)}, d.mode_values()[:, leg.node]
    phi, free = d.input_map(leg), d.free_response(leg)
    prefix = np.hstack([np.zeros((phi.shape[0], 1)), np.cumsum(phi, axis=1)])
    free_steps = N - 4  # each of on, i1, i2, on at least once; stars and bars for the rest
    cuts = np.array(list(itertools.combinations(range(free_steps + 5), 5)))
    lens = np.diff(np.hstack([np.full((len(cuts), 1), -1), cuts,
                              np.full((len(cuts), 1), free_steps + 5)]), axis=1) - 1
    lens += np.array([0, 1, 1, 1, 1, 0])
    ends = np.cumsum(lens, axis=1)
    starts = ends - lens
    found = []
    for tail in ("off", "i1"):
        labels = ["off", "on", "i1", "i2", "on", tail]
        sig = free[:, None] + sum(V[pos[l]] * (prefix[:, ends[:, j]] - prefix[:, starts[:, j]])
                                  for j, l in enumerate(labels))
        inside = np.all([(row.lo <= sig[row.signal]) & (sig[row.signal] <= row.hi)
                         for row in leg.final], axis=0)
        found += [np.repeat([pos[l] for l in labels], lens[i]) for i in np.flatnonzero(inside)]
    assert found, "no legal two-charging sequence of the thesis's shape meets the box"
    names = [[d.mode_names[i] for i in seq] for seq in found]
    assert names == [["on"] * 2 + ["i1"] * 11 + ["i2"] * 2 + ["on"] * 4 + ["off"]]  # the only one
    thesis_energy = CU2 + C * (VS**2 - 15.4**2)  # 0 -> 20 V, then 15.4 -> 20 V
    assert thesis_energy / 2 == pytest.approx(0.2814e-6, abs=5e-11)  # the printed µJ
    for seq in found:
        cost, check = sequence_cost(d, seq), check_sequence(d, seq)
        assert cost.legal and cost.charges == 2 and check.ok
        assert cost.energy_J == pytest.approx(thesis_energy, rel=1e-9)
    best = pzc.compile(s, task="measured")
    assert best.energy_J < thesis_energy - 1e-7  # 400 nJ against 562.84 nJ


def test_macro_computed_levels_from_fitted_components():
    """Actuator 1.53 nF, storage 1 nF, L = 1 mH, R = 354.3 Ω: transfer from 20 V into the
    empty storage, then take back from it without draining (charge conserved, the
    difference turned by -mu each half period): 6.988 V and 15.394 V."""
    s = spec("recovery_macro")
    d = pzc.build(s, "computed").switched
    ca, cs = 1.53e-9, 1e-9
    m = mu(1e-3, 354.3, ca, cs)
    assert m == pytest.approx(0.646, abs=5e-4)
    i1 = (ca * VS - cs * m * VS) / (ca + cs)
    us1 = i1 + m * VS
    i2 = (ca * i1 + cs * us1 + cs * m * (us1 - i1)) / (ca + cs)
    volts = {mode.name: float(mode.b[0]) for mode in d.modes}
    assert volts["i1"] == pytest.approx(i1, rel=1e-9) and volts["i1"] == pytest.approx(6.988, abs=5e-4)
    assert volts["i2"] == pytest.approx(i2, rel=1e-9) and volts["i2"] == pytest.approx(15.394, abs=5e-4)
    r = pzc.compile(s, task="computed")
    assert r.status == "optimal" and r.checked and r.charges == 1
    assert r.energy_J == pytest.approx(ca * VS**2, rel=1e-9)  # eq 3.12 with 1.53 nF
    exact = pzc.compile(s, task="computed", backend="enumerate")
    assert exact.status == "optimal" and exact.objective == pytest.approx(r.objective, rel=1e-9)


# --------------------------------------------------------------- 3.3.3 MEMS joint

def test_micro_recovery_one_charging_theta_pinned_and_cross_checked():
    s = spec("recovery_micro")
    r = pzc.compile(s, task="recovery")
    assert r.status == "optimal" and r.checked
    assert r.charges == 1 and r.energy_J == pytest.approx(CU2, rel=1e-9)
    # the only one-charging sequence in the box (checked by run enumeration): unique
    assert r.sequence == ["off"] * 4 + ["on"] * 3 + ["i1"] * 7 + ["i2"] * 6
    assert r.final["y"] == pytest.approx(0.129945, abs=1e-6)  # independent check: 0.12995
    for other in ("enumerate", "pyomo"):
        o = pzc.compile(s, task="recovery", backend=other)
        assert o.status == "optimal" and o.checked and o.charges == 1
        assert o.objective == pytest.approx(r.objective, rel=1e-9)
        assert o.final["y"] == pytest.approx(r.final["y"], abs=1e-9)


def test_micro_onoff_needs_three_chargings():
    s = spec("recovery_micro")
    r = pzc.compile(s, task="onoff")
    assert r.status == "optimal" and r.checked
    assert r.charges == 3 and r.energy_J == pytest.approx(3 * CU2, rel=1e-9)
    assert 0.129 <= r.final["y"] <= 0.131
    exact = pzc.compile(s, task="onoff", backend="enumerate")
    assert exact.status == "optimal" and exact.checked and exact.charges == 3
    assert exact.objective == pytest.approx(r.objective, rel=1e-9)


# ---------------------------------------------------------- 3.3.4 dynamic levels

def _assert_dynamic_optimum(r):
    assert r.status == "optimal" and r.checked
    assert r.objective_name == "maximize final us" and r.objective_unit == "V"
    assert r.objective == pytest.approx(10 * (1 + MU_200NH**3), rel=1e-9)
    assert r.objective == pytest.approx(16.2386, abs=1e-4)
    rows, _, _ = replay(r.sequence, MU_200NH)
    before = np.vstack([[0.0, 0.0], rows[:-1]])
    moved = [k for k, w in enumerate(r.sequence) if w == "w3" and not np.allclose(rows[k], before[k])]
    assert r.charges == 1 and len(moved) == 3  # three transfers that move charge
    assert r.energy_J == pytest.approx(CU2, rel=1e-9)
    assert r.metrics["average_power_W"] == pytest.approx(200e-6, rel=1e-9)
    # next motion: actuator from 0 V takes back what the storage holds, then one charging
    us = r.circuit_V[-1][1]
    back = us * (1 + MU_200NH) / 2
    assert r.metrics["next_step_power_W"] == pytest.approx(C * (VS**2 - back**2) / 2e-3, rel=1e-9)
    assert r.metrics["next_step_power_W"] == pytest.approx(86.64e-6, abs=0.01e-6)  # thesis 86.8
    assert_replayed(r)
    assert r.objective == pytest.approx(r.circuit_V[-1][1], rel=1e-12)


def test_dynamic_onoff_comparison_needs_two_chargings_not_three():
    """Thesis 3.3.4 quotes 600 µW (three chargings) for on-off control of this motion;
    two suffice (400 µW by eq 3.12, plus the 3 GOhm leakage), proved by enumeration."""
    s = spec("recovery_dynamic")
    r = pzc.compile(s, task="onoff")
    assert r.status == "optimal" and r.checked and r.charges == 2
    assert r.energy_J == pytest.approx(2 * CU2, rel=1e-3)
    assert r.metrics["average_power_W"] == pytest.approx(400e-6, rel=1e-3)
    exact = pzc.compile(s, task="onoff", backend="enumerate")
    assert exact.status == "optimal" and exact.charges == 2
    assert exact.objective == pytest.approx(r.objective, rel=1e-9)


def test_dynamic_levels_enumerate_proves_16_24_volts():
    r = pzc.compile(spec("recovery_dynamic"), task="dynamic", backend="enumerate")
    _assert_dynamic_optimum(r)
    assert r.certificate["proved_by"].startswith("enumerate")


def test_dynamic_levels_default_path_is_certified_by_the_dp():
    """HiGHS alone does not close this gap (bound 18.54 V after a minute); the exact DP
    runs first and its proof is named in the certificate."""
    r = pzc.compile(spec("recovery_dynamic"), task="dynamic", backend="highs",
                    solve_options=SolveOptions(time_limit=1.0))
    _assert_dynamic_optimum(r)
    cert = r.certificate
    assert "enumerate" in cert["proved_by"]
    assert cert["exact"]["status"] == "optimal"
    assert cert["exact"]["objective"] == pytest.approx(r.objective, rel=1e-12)
    milp = cert["milp"]
    if milp["bound"] is not None:  # a maximisation: the MILP bound can never be below
        assert milp["bound"] >= r.objective - 1e-6
    if milp["objective"] is not None:
        assert milp["objective"] <= r.objective + 1e-6
    assert_derived_bounds(r)


def test_least_energy_dynamic_is_one_charging_by_the_dp():
    r = pzc.compile(spec("recovery_dynamic"), task="least_energy", backend="enumerate")
    assert r.status == "optimal" and r.checked and r.energy_convention == "drawn"
    assert r.objective_name == "minimize energy"
    assert r.energy_J == pytest.approx(CU2, rel=1e-9) and r.charges == 1
    assert_replayed(r)


@pytest.mark.parametrize("backend", ["highs", "pyomo", "cvxpy"])
def test_least_energy_milp_back_ends_agree_with_the_dp_or_defer_to_it(backend):
    """With a bounded time the MILP either reaches the DP's 400 nJ or reports a worse
    incumbent with a bound below it, and the certificate names the DP as the prover."""
    if not milp_available(backend):
        pytest.skip(f"{backend} or its HiGHS interface is not installed")
    r = pzc.compile(spec("recovery_dynamic"), task="least_energy", backend=backend,
                    solve_options=SolveOptions(time_limit=2.0))
    assert r.status == "optimal" and r.checked
    assert r.energy_J == pytest.approx(CU2, rel=1e-9) and r.charges == 1
    assert_replayed(r)
    cert = r.certificate
    assert cert["exact"]["status"] == "optimal"
    assert cert["exact"]["objective"] == pytest.approx(CU2, rel=1e-9)
    milp = cert["milp"]
    assert "enumerate" in cert["proved_by"]
    if milp["objective"] is not None:
        assert milp["objective"] >= CU2 * (1 - 1e-6)
    if milp["bound"] is not None:
        assert milp["bound"] <= CU2 * (1 + 1e-6)
    if milp["status"] == "optimal":  # proved by the MILP as well: the same value
        assert milp["objective"] == pytest.approx(CU2, rel=1e-6)
        assert cert["proved_by"].startswith(milp["solver"])
    if milp["objective"] is None or milp["objective"] > CU2 * (1 + 1e-6):
        assert cert["answer_from"].startswith("enumerate")  # the DP's sequence is reported
    assert_derived_bounds(r)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["highs", "pyomo", "cvxpy"])
def test_least_energy_milp_alone_reaches_the_dp_optimum_given_time(backend):
    """The same motion at 1.5 ms (HiGHS proves it in about 20 s with hull products and
    edge flow; at 2 ms it does not within minutes): each MILP back end on its own, no
    certificate, proves the value the exact DP finds."""
    if not milp_available(backend):
        pytest.skip(f"{backend} or its HiGHS interface is not installed")
    text = (EXAMPLES / "recovery_dynamic.pzs").read_text()
    old = "horizon  2 ms\n    final    theta 0.14 rad +- 0.001 rad\n    final    omega 0 rad/s +- 1 rad/s\n    minimize energy"
    assert old in text
    s = pzc.loads(text.replace(old, old.replace("horizon  2 ms", "horizon  1.5 ms")))
    exact = pzc.compile(s, task="least_energy", backend="enumerate")
    assert exact.status == "optimal" and exact.energy_J == pytest.approx(CU2, rel=1e-9)
    r = pzc.compile(s, task="least_energy", backend=backend,
                    solve_options=SolveOptions(time_limit=300, certify=False))
    assert r.status == "optimal" and r.checked
    assert r.certificate["proved_by"] == r.certificate["milp"]["solver"]
    assert r.objective == pytest.approx(exact.objective, rel=1e-6)
    assert_replayed(r)


# ---------------------------------------------------------- 3.3.6 two actuators

TWO = ((0, (0.0, 0.0)), (1, (0.15, 0.0)))  # (node, start state) of leg1 and leg2


def test_two_actuators_coordinated_is_feasible_at_3_ms():
    r = pzc.compile(spec("two_actuators"), task="coordinated", backend="enumerate")
    assert r.status == "optimal" and r.checked and r.charges == 1
    assert r.circuit_nodes == ["u", "us"]
    assert r.final_inside == {"theta": True, "omega": True, "leg2.theta": True, "leg2.omega": True}
    assert r.objective == pytest.approx(14.2151, abs=1e-4)
    assert r.objective == pytest.approx(r.circuit_V[-1][1], rel=1e-12)
    assert_replayed(r, loads=TWO)  # both actuators inside their boxes by a ZOH replay


def test_two_actuators_too_short_names_the_shortest_horizon():
    r = pzc.compile(spec("two_actuators"), task="too_short")
    assert r.status == "infeasible" and not r.sequence
    shortest = r.diagnosis["shortest_horizon"]
    assert shortest["steps"] == 15 and shortest["horizon_s"] == pytest.approx(1.5e-3)
    assert any("1.5 ms" in h for h in r.diagnosis["help"])
    # and 15 steps really is feasible: the same boxes at 1.5 ms solve
    text = (EXAMPLES / "two_actuators.pzs").read_text()
    assert "horizon  1 ms" in text
    longer = pzc.loads(text.replace("horizon  1 ms", "horizon  1.5 ms"))
    ok = pzc.compile(longer, task="too_short", backend="enumerate")
    assert ok.status == "optimal" and ok.checked
    assert_replayed(ok, loads=TWO)


def test_two_actuators_hot_start_eq_3_12_answered_by_the_dp():
    r = pzc.compile(spec("two_actuators"), task="hot_start")  # default back end auto
    assert r.status == "optimal" and r.checked and r.energy_convention == "quadratic"
    assert r.energy_J == pytest.approx(852.135e-9, abs=0.01e-9)
    assert r.certificate["proved_by"].startswith("enumerate")
    assert r.certificate["milp"]["status"] == "not applicable"
    assert_replayed(r, c0=(0.0, 20.0), loads=TWO)
    exact = pzc.compile(spec("two_actuators"), task="hot_start", backend="enumerate")
    assert exact.objective == pytest.approx(r.objective, rel=1e-12)

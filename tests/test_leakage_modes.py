"""Actuator leakage on circuits with a continuous state (thesis Case 2).

The physics (docs/energy.md, "Case 2"): a leaky node connected to the supply stays at
Vs and the supply pays Vs²/R·Ts per sample (eq 3.13, the Case-1 cost-to-hold of eq
2.6); a floating leaky node discharges, keeping exp(-Ts/(R·C)) of its voltage over the
sample. The tests pin the numbers against the Case-1 twin of a supply/ground-only
circuit and against a hand simulation written here from the circuit equations.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pzc.pipeline
from pzc import cli
from pzc.solvers import SolveOptions, get_backend
from pzc.physics.recovery import RecoveryLoop
from pzc.diagnostics import PzcError

C, VS, R, TS = 1e-9, 20.0, 2e6, 1e-4  # 1 nF, 20 V, 2 MΩ, 0.1 ms: R·C = 2 ms
J, B_DAMP, K, GAIN = 1.4e-12, 2.7e-10, 4.4e-6, 2.8e-8  # Table 3.2

SPEC = """
actuator leg {
    inertia     1.4e-12 kg*m^2
    damping     2.7e-10 N*m*s/rad
    stiffness   4.4e-6 N*m/rad
    gain        2.8e-8 N*m/V
    capacitance 1 nF
    LEAK
}
circuit levels {
    supply 20 V
    level off 0 V
    level on  20 V
    off -> on  charge
    on  -> off drain
}
circuit modes {
    supply 20 V
    node u
    mode off drain  { u = 0 V }
    mode on  charge { u = supply }
    initial off
}
circuit recovery {
    supply     20 V
    inductance 200 nH
    resistance 2 Ohm
    node u
    node us 1 nF
    mode w1 charge  { u = supply, us = 0 V }
    mode w2 drain   { u = 0 V,    us = 0 V }
    mode w3 recover { exchange u us }
    mode w4 drain   { us = 0 V }
    mode w5 hold    { }
    mode w6 charge  { u = supply }
    mode w7 drain   { u = 0 V }
    initial w2
}
task case1 {
    actuator leg
    circuit  levels
    sample   0.1 ms
    horizon  2 ms
    final    theta 0.14 rad +- 0.001 rad
    final    omega 0 rad/s +- 1 rad/s
    minimize energy
}
task case2 {
    actuator leg
    circuit  modes
    sample   0.1 ms
    horizon  2 ms
    final    theta 0.14 rad +- 0.001 rad
    final    omega 0 rad/s +- 1 rad/s
    minimize energy
}
task short {
    actuator leg
    circuit  recovery
    sample   0.1 ms
    horizon  1 ms
    final    theta 0.06 rad +- 0.003 rad
    final    omega 0 rad/s +- 30 rad/s
    minimize energy
}
"""


def spec(leakage: str | None = "2 MOhm"):
    return pzc.pipeline.loads(SPEC.replace("LEAK", f"leakage {leakage}" if leakage else ""), "leak.pzs")


def test_supply_ground_mode_circuit_gives_the_case1_number():
    """Only supply and ground modes: nothing floats, so the Case-2 circuit is the Case-1
    on-off circuit and must cost the same: 2 chargings (C·Vs² each) plus 8 samples held
    at 20 V (Vs²/R·Ts = 20 nJ each) = 960 nJ; without leakage both are 800 nJ."""
    leaky, ideal = spec(), spec(None)
    r1 = pzc.pipeline.compile(leaky, "case1", backend="enumerate")
    r2 = pzc.pipeline.compile(leaky, "case2", backend="enumerate")
    assert r1.sequence == r2.sequence
    held = sum(v == VS for v in r2.input_V)
    by_hand = r2.charges * C * VS**2 + held * VS**2 / R * TS
    assert (r2.charges, held) == (2, 8)
    assert r1.energy_J == pytest.approx(960e-9, rel=1e-12)
    assert r2.energy_J == pytest.approx(by_hand, rel=1e-12) == pytest.approx(r1.energy_J, rel=1e-12)
    assert r2.objective == pytest.approx(r1.objective, rel=1e-12)
    assert r2.checked and r2.status == "optimal"
    for name in ("case1", "case2"):
        assert pzc.pipeline.compile(ideal, name, backend="enumerate").energy_J == pytest.approx(800e-9, rel=1e-12)


def test_milp_and_dp_agree_on_the_hold_energy():
    """The MILP's energy pass counts the same hold: HiGHS and the exact DP prove 960 nJ."""
    compiled = pzc.pipeline.build(spec(), "case2")
    milp = get_backend("highs").solve(compiled.lowered.ir, compiled.switched, SolveOptions())
    dp = get_backend("enumerate").solve(None, compiled.switched, SolveOptions())
    assert compiled.lowered.invert(milp).objective == pytest.approx(960e-9, rel=1e-9)
    assert dp.objective == pytest.approx(960e-9, rel=1e-12)


def hand_run(sequence):
    """Node voltages (u, us) per step, written from the circuit equations: supply and
    ground hold a node, the exchange is the loop of eqs 3.6-3.9, and u floats (and
    discharges through R) in every mode that does not connect it to a source."""
    loop = RecoveryLoop(200e-9, 2.0, C, C)
    d = math.exp(-TS / (R * C))
    u, s, out, energy = 0.0, 0.0, [], 0.0
    for m in sequence:
        if m in ("w1", "w6"):
            energy += C * VS * (VS - u) + VS**2 / R * TS  # charge from u(k-1), then hold
            u = VS
        if m in ("w1", "w2", "w4"):
            s = 0.0
        if m in ("w2", "w7"):
            u = 0.0
        if m == "w3":
            u, s = loop.exchange(u, s) if u >= s else loop.exchange(s, u)[::-1]
        if m in ("w3", "w4", "w5"):
            u *= d
        out.append((u, s))
    return np.array(out), energy


def integrate_leg(volts):
    """theta, omega at the end: J θ'' + b θ' + k θ = G u with u held per sample."""
    x = np.zeros(2)
    for v in volts:
        sol = solve_ivp(lambda t, y: [y[1], (GAIN * v - B_DAMP * y[1] - K * y[0]) / J],
                        (0.0, TS), x, method="DOP853", rtol=1e-11, atol=1e-14)
        x = sol.y[:, -1]
    return x


def test_recovery_circuit_with_leakage_matches_a_hand_simulation():
    """The exact DP's optimum on the seven-mode circuit lets u float (and discharge);
    its energy, node voltages and final state equal the hand simulation, the
    independent check passes, and the energy is above the leakage-free optimum."""
    res = pzc.pipeline.compile(spec(), "short", backend="enumerate")
    assert res.status == "optimal" and res.checked
    circuit, energy = hand_run(res.sequence)
    np.testing.assert_allclose(res.circuit_V, circuit, rtol=0, atol=1e-9)
    assert res.energy_J == pytest.approx(energy, rel=1e-12)
    assert res.energy_J == pytest.approx(420e-9, rel=1e-12)  # one charging + one held sample
    floating = [m for m in res.sequence if m in ("w3", "w4", "w5")]
    assert floating and circuit[res.sequence.index(floating[0]), 0] < VS  # it did discharge
    theta, omega = integrate_leg(circuit[:, 0])
    assert res.final["theta"] == pytest.approx(theta, abs=1e-9)
    assert res.final["omega"] == pytest.approx(omega, abs=1e-6)
    assert any("leakage 2e+06 Ohm on node u" in n and "0.951229" in n for n in res.notes)
    ideal = pzc.pipeline.compile(spec(None), "short", backend="enumerate")
    assert ideal.energy_J == pytest.approx(400e-9, rel=1e-12) and ideal.energy_J < res.energy_J


@pytest.mark.slow
def test_recovery_circuit_milp_proves_the_dp_optimum():
    """HiGHS on the lowered MILP (its big-M bounds from the decaying maps) reaches the
    DP's 420 nJ on the floating-node task."""
    compiled = pzc.pipeline.build(spec(), "short")
    milp = get_backend("highs").solve(compiled.lowered.ir, compiled.switched, SolveOptions())
    assert compiled.lowered.invert(milp).objective == pytest.approx(420e-9, rel=1e-9)


def test_osqp_heuristic_and_receding_loop_see_the_same_maps():
    """The OSQP heuristic's recount and the closed loop without disturbance reproduce the
    open-loop energy with the hold cost (they use the task's maps and step energy)."""
    res = pzc.pipeline.compile(spec(), "case2", backend="osqp")
    assert res.checked and res.energy_J == pytest.approx(960e-9, rel=1e-9)
    from pzc.analysis.receding import run_receding

    loop = run_receding(pzc.pipeline.build(spec(), "short"))
    assert loop.closed.energy_J == pytest.approx(420e-9, rel=1e-12) == loop.open.energy_J
    np.testing.assert_allclose(loop.closed_nodes[1:], hand_run([loop.levels[m] for m in loop.closed.levels])[0],
                               atol=1e-9)


def test_leaky_node_held_at_another_constant_is_refused_with_its_position():
    text = SPEC.replace("LEAK", "leakage 2 MOhm").replace("mode w5 hold    { }", "mode w5 hold    { u = 5 V }")
    with pytest.raises(PzcError) as exc:
        pzc.pipeline.loads(text, "leak.pzs")  # the semantic stage: `pzc check` reports it
    d = exc.value.first
    assert "mode 'w5' holds node 'u' at 5 V from a source that is neither the supply nor ground" in d.message
    line = text.splitlines().index("    mode w5 hold    { u = 5 V }") + 1
    assert (d.code, d.span.line, d.span.column) == ("E-leaky-hold", line, 23)  # at `u = 5 V`
    assert "`u = supply` or `u = 0 V`" in d.expected


def test_cli_json_reports_the_hold_energy(tmp_path, capsys):
    path = tmp_path / "leak.pzs"
    path.write_text(SPEC.replace("LEAK", "leakage 2 MOhm"))
    assert cli.main(["compile", str(path), "--task", "case2", "--backend", "enumerate", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["energy_J"] == pytest.approx(960e-9, rel=1e-12)
    assert out["metrics"]["average_power_W"] == pytest.approx(480e-6, rel=1e-12)


def test_dynamic_leaky_example_loses_storage_voltage():
    """examples/recovery_dynamic.pzs: Table 3.2's 3 GΩ costs the storage 3.7 mV
    (16.2386 V ideal, the thesis's 16.24 V) and one held sample (13.3 pJ)."""
    spec = pzc.pipeline.load("examples/recovery_dynamic.pzs")
    leaky = pzc.pipeline.compile(spec, "dynamic_leaky", backend="enumerate")
    ideal = pzc.pipeline.compile(spec, "dynamic", backend="enumerate")
    assert leaky.status == ideal.status == "optimal" and leaky.checked and ideal.checked
    assert ideal.objective == pytest.approx(16.2386, abs=5e-5)
    assert leaky.objective == pytest.approx(16.23485, abs=5e-6)
    assert leaky.energy_J == pytest.approx(400e-9 + 400 / 3e9 * 1e-4, rel=1e-12)

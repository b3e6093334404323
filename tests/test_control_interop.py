"""python-control interop (pzc.builder.control, docs/python.md "python-control"):
an actuator from a control system, its discretised plant back, equal to control.c2d."""
from __future__ import annotations

import numpy as np
import pytest

import pzc

control = pytest.importorskip("control", reason="python-control is an optional extra: pip install 'pzc[control]'")

ONOFF = dict(supply="20 V", levels={"off": "0 V", "on": "20 V"},
             edges=[("off", "on", "charge"), ("on", "off", "drain")])
Z = np.exp(1j * np.linspace(0.05, 3.1, 9))  # points on the unit circle
TS = 5e-4


def plant_of(actuator, sample="0.5 ms", final=None):
    task = pzc.Task("t", actuator=actuator.name, circuit="onoff", sample=sample, horizon="10 ms",
                    final=final or {"y": "0.5 V +- 0.1 V"}, minimize="energy")
    compiled = pzc.build(pzc.spec(actuator, pzc.Circuit("onoff", **ONOFF), task), "t")
    return compiled, pzc.to_control(compiled)


def assert_same_response(discrete, reference):
    ours, theirs = control.tf(discrete)(Z), reference(Z)
    assert discrete.dt == pytest.approx(reference.dt, rel=1e-12)
    assert np.max(np.abs(ours - theirs) / np.abs(theirs)) < 1e-9


@pytest.mark.parametrize("system", [
    control.tf([64151], [1, 14, 40350]),
    control.ss([[0, 1], [-40350, -14]], [[0], [64151]], [[1, 0]], 0),
    control.tf([2e3, 5e5], [1, 30, 4e4, 1e5]),  # a zero, third order
], ids=["tf", "ss", "tf-zero"])
def test_continuous_system_is_discretised_as_control_c2d(system):
    actuator = pzc.Actuator.from_control(system, "bimorph", capacitance="1 nF", output="V")
    _, plant = plant_of(actuator)
    assert_same_response(plant[0, 0], control.c2d(system, TS, "zoh"))


def test_round_trip_control_pzc_control():
    """control -> pzc (continuous) -> control (discrete) -> pzc (discrete) -> control."""
    system = control.tf([64151], [1, 14, 40350])
    _, plant = plant_of(pzc.Actuator.from_control(system, "a", capacitance="1 nF", output="V"))
    again = pzc.Actuator.from_control(plant, "b", capacitance="1 nF", states={"y": "V", "ydot": "V/s"})
    _, back = plant_of(again)
    np.testing.assert_allclose(back.A, plant.A, rtol=1e-12, atol=0)
    np.testing.assert_allclose(back.B, plant.B, rtol=1e-12, atol=0)
    assert back.dt == plant.dt and back.output_labels == ["y", "ydot"]


def test_discrete_actuator_from_control_equals_the_parsed_discrete_actuator():
    from pzc.ir.text import to_text

    A, B = [[0.984, 9.795e-5], [-270.343, 0.955]], [[1.273e-4], [2.527]]
    joint = control.ss(A, B, np.eye(2), 0, 1e-4)
    built = pzc.Actuator.from_control(joint, "joint", states={"theta": "rad", "omega": "rad/s"},
                                      capacitance="1 nF")
    text = pzc.Actuator("joint", A=A, B=[1.273e-4, 2.527], sample="0.1 ms", states="theta rad, omega rad/s",
                        capacitance="1 nF")
    final = {"theta": "0.01 rad +- 0.005 rad", "omega": "0 rad/s +- 50 rad/s"}
    (c1, _), (c2, _) = plant_of(built, "0.1 ms", final), plant_of(text, "0.1 ms", final)
    assert to_text(c1.lowered.ir) == to_text(c2.lowered.ir)


def test_compile_with_a_control_actuator_and_a_pzs_file(tmp_path):
    path = tmp_path / "rest.pzs"
    path.write_text("circuit onoff {\n supply 20 V\n level off 0 V\n level on 20 V\n off -> on charge\n"
                    " on -> off drain\n}\ntask volts {\n actuator bimorph\n circuit onoff\n sample 1 ms\n"
                    " horizon 20 ms\n final y 0.5 V +- 0.1 V\n minimize energy\n}\n")
    actuator = pzc.Actuator.from_control(control.tf([64151], [1, 14, 40350]), "bimorph", capacitance="1 nF",
                                         output="V")
    result = pzc.compile(pzc.spec(actuator, path), "volts")
    reference = pzc.compile(pzc.load(pzc.__file__.replace("pzc/__init__.py", "examples/bimorph.pzs")), "volts")
    assert result.status == "optimal"
    assert result.objective == pytest.approx(reference.objective, rel=1e-9)


def test_discrete_system_without_state_names_is_refused():
    with pytest.raises(pzc.PzcError) as err:
        pzc.Actuator.from_control(control.ss([[0.9]], [[1.0]], [[1.0]], 0, 1e-3), "d")
    assert "states=" in err.value.first.message


def test_mimo_and_wrong_types_are_refused_with_what_was_expected():
    with pytest.raises(pzc.PzcError) as err:
        pzc.Actuator.from_control(control.ss(np.eye(2) * -1, np.eye(2), np.eye(2), 0), "m")
    assert "2 inputs" in err.value.first.message and "sys[0, 0]" in err.value.first.help
    with pytest.raises(pzc.PzcError) as err:
        pzc.Actuator.from_control("1/(s+1)", "m")
    assert "control.StateSpace" in err.value.first.message


def test_discrete_system_at_another_sample_time_is_resampled_or_refused_as_in_a_file():
    """As for a discrete actuator in a .pzs file: resampled through its continuous
    equivalent (eq 2.3 inverted), E-resampling when it has none (a negative eigenvalue)."""
    system = control.c2d(control.tf([64151], [1, 14, 40350]), 1e-4, "zoh")
    states = {"y": "V", "ydot": "V/s"}
    _, plant = plant_of(pzc.Actuator.from_control(system, "a", capacitance="1 nF", states=states))
    output = control.ss(plant.A, plant.B, control.ss(system).C, 0, plant.dt)  # y = C x, x resampled
    assert_same_response(output, control.c2d(control.tf([64151], [1, 14, 40350]), TS, "zoh"))
    flipping = control.ss([[-0.5, 0.0], [0.0, 0.9]], [[1.0], [1.0]], np.eye(2), 0, 1e-4)
    with pytest.raises(pzc.PzcError) as err:
        plant_of(pzc.Actuator.from_control(flipping, "a", capacitance="1 nF", states=states))
    assert err.value.first.code.value == "E-resampling"


def test_missing_control_gives_the_install_hint(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "control", None)
    with pytest.raises(pzc.PzcError) as err:
        pzc.Actuator.from_control(object(), "a")
    assert "pip install 'pzc[control]'" in err.value.first.help

"""Semantic model of valid specs: SI values, forms, signals, defaults."""
import numpy as np
import pytest

from pzc.semantic import model
from pzc.semantic.analyser import analyse
from pzc.semantic.signals import signal_infos
from tests.test_parser import BRIEF

CIRCUIT = """
circuit onoff { supply 20 V  level off 0 V  level on 20 V  off -> on charge  on -> off drain }
"""


@pytest.fixture(scope="module")
def brief():
    return analyse(BRIEF, "brief.pzs")


def test_physical_actuator_in_si(brief):
    leg = brief.actuators["leg"]
    assert isinstance(leg, model.PhysicalActuator)
    assert (leg.inertia, leg.damping, leg.stiffness, leg.gain) == pytest.approx((1.4e-12, 3.4e-11, 3.2e-6, 8e-8))
    assert leg.electrical.capacitance == pytest.approx(1e-9)
    assert leg.electrical.leakage == pytest.approx(3e9)
    assert leg.electrical.capacitance_span.line == 7


def test_transfer_actuator_is_monic(brief):
    tf = brief.actuators["bimorph"]
    assert tf.num == (64151.0,) and tf.den == (1.0, 14.0, 40350.0)
    assert tf.output_unit == "V" and tf.electrical.leakage is None
    assert [(s.name, s.unit) for s in signal_infos(tf)] == [("y", "V"), ("ydot", "V/s")]


def test_discrete_actuator(brief):
    joint = brief.actuators["joint"]
    assert joint.A == ((0.984, 9.795e-5), (-270.343, 0.955))
    assert joint.B == (1.273e-4, 2.527)
    assert joint.sample == pytest.approx(1e-4)
    assert [(s.name, s.unit) for s in joint.states] == [("theta", "rad"), ("omega", "rad/s")]


def test_circuit(brief):
    c = brief.circuits["onoff"]
    assert c.supply == 20 and c.initial == "off"
    assert [(lv.name, lv.voltage, lv.span.line) for lv in c.levels] == [("off", 0, 28), ("on", 20, 29)]
    assert [(e.source, e.target, e.kind) for e in c.edges] == [("off", "on", "charge"), ("on", "off", "drain")]


def test_task(brief):
    t = brief.task()
    assert (t.name, t.actuator, t.circuit) == ("step", "leg", "onoff")
    assert t.sample == pytest.approx(1e-4) and t.steps == 20
    assert [(s.signal, s.value) for s in t.start] == [("theta", 0), ("omega", 0)]
    theta = t.final[0]
    assert (theta.signal, theta.target, theta.tolerance) == ("theta", pytest.approx(0.3), pytest.approx(0.03))
    assert t.final[1].tolerance == 50
    assert t.objective.kind == "energy" and t.objective.span.line == 42
    for key in ("actuator", "circuit", "sample", "horizon", "objective", "start"):
        assert key in t.spans
    assert t.spans["horizon"].line == 38 and t.spans["start"].line == 39
    assert (t.span.line, t.span.end_line) == (34, 43)


def test_third_order_transfer_function():
    spec = analyse("actuator t3 { transfer 2*(s + 3) / ((s + 1)*(2*s^2 + 4*s + 10)) output mV }")
    tf = spec.actuators["t3"]
    assert np.allclose(tf.den, [1, 3, 7, 5])
    assert np.allclose(tf.num, [1e-3, 3e-3])  # mV -> V, divided by the leading 2
    assert tf.output_unit == "V"
    # order 3, relative degree 2: y and d1y are well defined
    assert [(s.name, s.unit) for s in signal_infos(tf)] == [("y", "V"), ("d1y", "V/s")]


def test_transfer_with_constant_numerator_order_3_and_1():
    spec = analyse("actuator a { transfer 1/(s^3 + 1) output rad } actuator b { transfer 5/(s+2) output V }")
    assert [s.name for s in signal_infos(spec.actuators["a"])] == ["y", "d1y", "d2y"]
    assert [s.unit for s in signal_infos(spec.actuators["a"])] == ["rad", "rad/s", "rad/s^2"]
    assert [s.name for s in signal_infos(spec.actuators["b"])] == ["y"]


def test_eq_216_form_with_powers():
    spec = analyse("actuator a { transfer 1.9656e4 / (s^2 + 2*0.0547*1766.4*s + 1766.4^2) output V }")
    tf = spec.actuators["a"]
    assert np.allclose(tf.den, [1, 2 * 0.0547 * 1766.4, 1766.4 ** 2])


def test_three_by_three_discrete_and_task_default_sample():
    src = """
    actuator d3 {
        A [[1, 0.1, 0], [0, 1, 0.1], [0, 0, 0.5]]
        B [[0], [0], [1]]
        sample 1 ms
        states x mm, v m/s, a m/s^2
    }""" + CIRCUIT + """
    task t { actuator d3  circuit onoff  steps 5  final x 1 mm +- 0.1 mm  minimize switches }
    """
    spec = analyse(src)
    d3 = spec.actuators["d3"]
    A = np.array(d3.A)
    # x in mm is rescaled to m: A_si = D A D^-1, B_si = D B with D = diag(1e-3, 1, 1)
    assert A[0, 1] == pytest.approx(0.1e-3) and A[1, 2] == pytest.approx(0.1)
    assert d3.B == (0, 0, 1)
    assert [s.unit for s in d3.states] == ["m", "m/s", "m/s^2"]
    t = spec.task("t")
    assert t.sample == pytest.approx(1e-3) and "sample_default" in t.spans
    assert t.final[0].target == pytest.approx(1e-3) and t.final[0].tolerance == pytest.approx(1e-4)
    assert t.objective.kind == "switches" and t.start == ()


def test_four_by_four_and_resampling_allowed():
    src = """actuator d4 { A [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]] B [1,1,1,1] sample 1 ms
        states a V, b V, c V, d V }""" + CIRCUIT + """
        task t { actuator d4 circuit onoff sample 0.5 ms horizon 2 ms final a 1 V +- 1 V
                 minimize switches limit charges 2 }"""
    t = analyse(src).task()
    assert (t.sample, t.steps, t.charge_limit) == (pytest.approx(5e-4), 4, 2)
    assert "sample_default" not in t.spans


def test_initial_level_and_steps():
    src = """actuator p { inertia 1 kg*m^2 damping 1 N*m*s/rad stiffness 1 N*m/rad gain 1 N*m/V }
    circuit c { supply 10 V level lo 0 V level mid 5 V level hi 10 V initial mid
                mid -> hi charge hi -> lo drain lo -> mid charge }
    task t { actuator p circuit c sample 1 ms steps 20 final theta 0 deg +- 1 deg minimize switches }"""
    spec = analyse(src)
    assert spec.circuits["c"].initial == "mid"
    t = spec.task()
    assert t.steps == 20 and t.final[0].tolerance == pytest.approx(np.pi / 180)
    assert t.spans["steps"].line == 4


def test_units_spellings():
    from pzc.semantic.units import resolve, si_factor
    from pzc.grammar.parser import parse
    for text, factor in [("ms", 1e-3), ("us", 1e-6), ("nF", 1e-9), ("uH", 1e-6), ("GOhm", 1e9),
                         ("MOhm", 1e6), ("kOhm", 1e3), ("Ohm", 1), ("ohm", 1), ("mg", 1e-6),
                         ("uW", 1e-6), ("nJ", 1e-9), ("uJ", 1e-6), ("mm", 1e-3)]:
        unit = parse(f"circuit c {{ supply 1 {text} }}").blocks[0].get("supply").value.unit
        assert si_factor(resolve(unit)) == pytest.approx(factor), text

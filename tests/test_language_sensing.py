"""Sensor-scheduling fields (thesis chapter IV, eq 4.1): values and positioned errors."""
import pytest

from pzc.semantic.analyser import analyse
from tests.test_language_errors import one, where

SPEC = """actuator leg {{
    A [[0.984, 9.795e-5], [-270.343, 0.955]]
    B [1.273e-4, 2.527]
    sample 0.1 ms
    states theta rad, omega rad/s
}}
circuit onoff {{ supply 20 V level off 0 V level on 20 V off -> on charge on -> off drain }}
task s {{
    actuator leg
    circuit onoff
    steps 25
    {start}
    final theta 0.1 rad
    final omega 0 rad/s
    weight theta 5.3141e4 s^-2
    minimize error
    {noise}
    {sensing}
}}
"""
DEFAULTS = dict(start="start theta 0 rad +- 0.01 rad, omega 0 rad/s +- 10 rad/s",
                noise="disturbance noise input 3.1623 V",
                sensing="sensor theta 0.01 rad measurements 2 updates 1 delay 0.3 ms montecarlo 500")


def src(**kw):
    return SPEC.format(**{**DEFAULTS, **kw})


def test_the_section_4_4_task():
    t = analyse(src(), "s.pzs").tasks["s"]
    assert [(s.signal, s.value, s.spread) for s in t.start] == [("theta", 0, 0.01), ("omega", 0, 10)]
    assert t.disturbance.input_noise == pytest.approx(3.1623) and t.disturbance.noise == ()
    sensing = t.sensing
    assert [(s.signal, s.noise) for s in sensing.sensors] == [("theta", 0.01)]
    assert (sensing.measurements, sensing.updates, sensing.delay, sensing.montecarlo) == (2, 1, 3, 500)


def test_defaults():
    t = analyse(src(sensing="sensor theta 10 mrad"), "s.pzs").tasks["s"]
    assert (t.sensing.measurements, t.sensing.updates, t.sensing.delay, t.sensing.montecarlo) == (1, 1, 0, 1000)
    assert t.sensing.sensors[0].noise == pytest.approx(0.01)
    assert analyse(src(sensing=""), "s.pzs").tasks["s"].sensing is None


def test_more_updates_than_measurements():
    d = one(src(sensing="sensor theta 0.01 rad measurements 1 updates 2"))
    assert where(d) == ("E-schedule", 18, 42) and "b <= a" in d.expected


def test_sensing_fields_need_a_sensor():
    d = one(src(sensing="measurements 2"))
    assert where(d) == ("E-missing-field", 18, 5) and "sensor" in d.expected


def test_delay_must_be_whole_samples():
    d = one(src(sensing="sensor theta 0.01 rad delay 0.25 ms"))
    assert d.code == "E-whole" and "whole number of samples" in d.message


def test_unknown_sensor_signal_suggests():
    d = one(src(sensing="sensor thetta 0.01 rad"))
    assert where(d) == ("E-unknown-name", 18, 12) and d.help == "did you mean 'theta'?"


def test_sensor_noise_needs_the_signal_unit():
    d = one(src(sensing="sensor theta 0.01 V"))
    assert d.code == "E-dimension" and d.span.line == 18


def test_input_noise_is_in_volts_and_spread_is_not_allowed_in_noise():
    assert one(src(noise="disturbance noise input 3 rad")).code == "E-dimension"
    d = one(src(noise="disturbance noise theta 0.1 rad +- 1 rad"))
    assert d.code == "E-spread" and "no spread" in d.message


def test_negative_spread():
    d = one(src(start="start theta 0 rad +- -0.01 rad"))
    assert where(d) == ("E-sign", 12, 26) and "cannot be negative" in d.message

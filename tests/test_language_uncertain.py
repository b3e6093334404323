"""Parameter ranges, `robust` lines, `minimize error` with `weight`: values and errors."""
import math

import pytest

from pzc.semantic.analyser import analyse
from tests.test_language_errors import one, where

ACT = """actuator leg {{
    inertia     {inertia}
    damping     3.4e-11 N*m*s/rad
    stiffness   {stiffness}
    gain        {gain}
    capacitance {cap}
}}
circuit onoff {{ supply 20 V level off 0 V level on 20 V off -> on charge on -> off drain }}
task t {{
    actuator leg
    circuit onoff
    sample 0.1 ms
    horizon 2 ms
    {final}
    {objective}
    {extra}
}}
"""
DEFAULTS = dict(inertia="1.4e-12 kg*m^2", stiffness="3.2e-6 N*m/rad +- 10 %", gain="8e-8 N*m/V",
                cap="1 nF", final="final theta 0.3 rad +- 0.03 rad", objective="minimize energy",
                extra="robust")


def src(**kw):
    return ACT.format(**{**DEFAULTS, **kw})


@pytest.mark.parametrize("text, lo, hi, nominal", [
    ("3.2e-6 N*m/rad +- 10 %", 2.88e-6, 3.52e-6, 3.2e-6),
    ("3.2e-6 N*m/rad ± 0.4e-6 N*m/rad", 2.8e-6, 3.6e-6, 3.2e-6),
    ("2.8e-6 .. 3.6e-6 N*m/rad", 2.8e-6, 3.6e-6, 3.2e-6),          # nominal: the midpoint
    ("2.8e-6..3.6e-6 N*m/rad", 2.8e-6, 3.6e-6, 3.2e-6),            # no spaces needed
    ("3e-6 N*m/rad in 2.8e-3 N*mm/rad .. 3.6e-6 N*m/rad", 2.8e-6, 3.6e-6, 3e-6),  # units per end
])
def test_range_spellings(text, lo, hi, nominal):
    spec = analyse(src(stiffness=text), "r.pzs")
    act = spec.actuators["leg"]
    (r,) = act.ranges
    assert (r.field, r.lo, r.hi, r.nominal) == pytest.approx(("stiffness", lo, hi, nominal)) or (
        r.field == "stiffness" and math.isclose(r.lo, lo) and math.isclose(r.hi, hi))
    assert act.stiffness == pytest.approx(nominal)
    assert spec.tasks["t"].robust.samples == 500


def test_robust_settings():
    spec = analyse(src(extra="robust starts 3, samples 50, seed 9, iterations 4"), "r.pzs")
    r = spec.tasks["t"].robust
    assert (r.starts, r.samples, r.seed, r.iterations) == (3, 50, 9, 4)


def test_range_on_capacitance_is_refused():
    d = one(src(cap="1 nF +- 5 %"))
    assert where(d) == ("E-param-range", 6, 17) and "cannot be given as a range" in d.message
    assert "inertia, damping, stiffness or gain" in d.help


def test_backwards_range():
    d = one(src(stiffness="3.6e-6 .. 2.8e-6 N*m/rad"))
    assert where(d) == ("E-param-range", 4, 17) and "runs backwards" in d.message and d.help == "swap the two ends"


def test_nominal_outside_range():
    d = one(src(stiffness="4e-6 N*m/rad in 2.8e-6 .. 3.6e-6 N*m/rad"))
    assert where(d) == ("E-param-range", 4, 17) and "outside its range" in d.message


def test_percent_out_of_bounds():
    d = one(src(stiffness="3.2e-6 N*m/rad +- 120 %"))
    assert d.code == "E-percent" and d.span.line == 4 and d.text == "120"


def test_inertia_range_reaching_zero_and_gain_crossing_zero():
    d = one(src(inertia="1e-12 .. 2e-12 kg*m^2 ", stiffness="3.2e-6 N*m/rad", extra="",
                gain="-1e-8 .. 8e-8 N*m/V"))
    assert where(d) == ("E-zero-gain", 5, 17) and "contains zero" in d.message


def test_range_unit_of_the_wrong_dimension():
    d = one(src(stiffness="3.2e-6 N*m/rad +- 0.1 V"))
    assert d.code == "E-dimension" and d.span.line == 4


def test_robust_without_ranges():
    d = one(src(stiffness="3.2e-6 N*m/rad"))
    assert where(d) == ("E-param-range", 16, 5) and "no parameter ranges" in d.message
    assert "+- 10 %" in d.help


def test_unknown_robust_setting_suggests():
    d = one(src(extra="robust sampels 10"))
    assert where(d) == ("E-unknown-name", 16, 12) and d.help == "did you mean 'samples'?"


def test_robust_setting_must_be_whole():
    d = one(src(extra="robust starts 2.5"))
    assert d.code == "E-whole" and d.text == "2.5"


# ---- minimize error / weight / target-only final lines -------------------------------

def test_weights_default_to_one_and_follow_the_lines():
    spec = analyse(src(final="final theta 0.3 rad\n    final omega 0 rad/s +- 50 rad/s",
                       objective="minimize error\n    weight theta 5.3141e4 s^-2", extra=""), "e.pzs")
    theta, omega = spec.tasks["t"].final
    assert theta.tolerance == math.inf and theta.weight == pytest.approx(5.3141e4)
    assert omega.tolerance == 50 and omega.weight == 1.0


def test_target_without_tolerance_needs_minimize_error():
    d = one(src(final="final theta 0.3 rad", extra=""))
    assert where(d) == ("E-missing-field", 14, 5) and "no tolerance" in d.message
    assert "minimize error" in d.help


def test_weight_without_minimize_error():
    d = one(src(extra="weight theta 2 s^-2"))
    assert where(d) == ("E-unused-field", 16, 5) and "only used by `minimize error`" in d.message


def test_weight_terms_must_share_a_unit():
    d = one(src(final="final theta 0.3 rad\n    final omega 0 rad/s", extra="",
                objective="minimize error\n    weight theta 4 s^-2\n    weight omega 2 s"))
    assert where(d) == ("E-dimension", 18, 5) and "different units" in d.message


def test_weight_needs_a_final_line():
    d = one(src(extra="", objective="minimize error\n    weight omega 1"))
    assert where(d) == ("E-missing-field", 16, 5) and "no final line" in d.message

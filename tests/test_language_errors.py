"""Bad input: each error pinned to its code, line, column, text, expected and help."""
import pytest

from pzc.semantic.analyser import analyse
from pzc.diagnostics import PzcError, render
from tests.test_parser import BRIEF


def diags(source):
    with pytest.raises(PzcError) as info:
        analyse(source, "bad.pzs")
    return info.value.diagnostics


def one(source):
    found = diags(source)
    assert len(found) == 1, [d.message for d in found]
    return found[0]


def where(d):
    return d.code, d.span.line, d.span.column


def swap(old, new):
    assert old in BRIEF
    return BRIEF.replace(old, new, 1)


def test_missing_closing_brace():
    d = one(swap("    leakage     3 GOhm\n}", "    leakage     3 GOhm\n"))
    assert where(d) == ("E-syntax", 12, 1) and d.text == "actuator"
    assert "'}'" in d.expected and "RBRACE" not in d.expected
    assert "'}' is missing" in d.help


def test_missing_brace_at_end_of_file():
    d = one(BRIEF.rstrip()[:-1])
    assert d.code == "E-syntax" and d.span.line == 42 and "add '}'" in d.help


def test_misspelled_field_keyword():
    d = one(swap("    stiffness", "    stifness"))
    assert where(d) == ("E-syntax", 5, 5) and d.text == "stifness"
    assert d.help == "did you mean 'stiffness'?"
    assert "__ANON" not in d.expected and "stiffness" in d.expected


def test_misspelled_circuit_keyword():
    d = one(swap("    level on  20 V", "    levle on  20 V"))
    assert where(d) == ("E-syntax", 29, 5) and d.help == "did you mean 'level'?"


def test_missing_unit():
    d = one(swap("sample   0.1 ms", "sample   0.1"))
    assert d.code == "E-syntax" and d.span.line == 38 and "unit" in d.expected


def test_unexpected_character():
    d = one(swap("inertia     1.4e-12", "inertia     $1.4e-12"))
    assert where(d) == ("E-syntax", 3, 17) and d.text == "$"


def test_unknown_actuator_name():
    d = one(swap("actuator leg\n", "actuator lge\n"))
    assert where(d) == ("E-unknown-name", 35, 14) and d.text == "lge"
    assert d.help == "did you mean 'leg'?"


def test_wrong_dimension():
    d = one(swap("3.2e-6 N*m/rad", "3.2e-6 N*m/s"))
    assert where(d) == ("E-dimension", 5, 24) and d.text == "N*m/s"
    assert d.expected == "a quantity in N*m/rad"


def test_final_in_wrong_dimension():
    d = one(swap("final    omega 0 rad/s", "final    omega 0 rad"))
    assert where(d) == ("E-dimension", 41, 22) and d.expected == "a quantity in rad/s"


def test_unknown_unit():
    d = one(swap("3 GOhm", "3 GOhn"))
    assert where(d) == ("E-unit", 8, 19) and d.text == "GOhn" and "GOhm" in d.help


def test_missing_gain():
    d = one(swap("    gain        8e-8 N*m/V\n", ""))
    assert where(d) == ("E-missing-field", 2, 10) and "'gain'" in d.message
    assert "N*m/V" in d.help


def test_non_proper_transfer_function():
    d = one(swap("64151 / (s^2", "s^3 / (s^2"))
    assert where(d) == ("E-transfer", 13, 17)
    assert "strictly proper" in d.expected and "after the horizon" in d.help


def test_biproper_transfer_function():
    d = one(swap("64151 / (s^2", "s^2 / (s^2"))
    assert d.code == "E-transfer" and "biproper" in d.message


@pytest.mark.parametrize("expr,column", [("1 / (s - s)", 22), ("1 / (s + x)", 26), ("1 / s^s", 23)])
def test_transfer_expression_errors(expr, column):
    d = one(swap("64151 / (s^2 + 14*s + 40350)", expr))
    assert where(d) == ("E-transfer", 13, column)


def test_zero_horizon():
    d = one(swap("horizon  2 ms", "horizon  0 ms"))
    assert where(d) == ("E-horizon", 38, 14) and d.message == "zero horizon"


def test_zero_steps():
    d = one(swap("horizon  2 ms", "steps 0"))
    assert where(d) == ("E-horizon", 38, 11) and d.message == "zero horizon"


def test_horizon_not_multiple_of_sample():
    d = one(swap("horizon  2 ms", "horizon  2.05 ms"))
    assert where(d) == ("E-horizon", 38, 14)
    assert "`horizon 2 ms` (20 steps)" in d.help and "`horizon 2.1 ms` (21 steps)" in d.help


def test_unreachable_level():
    d = one(swap("    off -> on   charge", "    on -> on2 charge"))
    # 'on -> on2' refers to an unknown level; use a real three-level circuit instead
    assert d.code == "E-unknown-name"
    src = swap("    off -> on   charge          # a 'charge' edge draws energy from the supply\n", "")
    d = one(src)
    assert where(d) == ("E-unreachable", 29, 5) and d.text == "on"
    assert d.message == "level 'on' cannot be reached from the initial level 'off'"
    assert "off -> on" in d.help


def test_final_on_unknown_signal():
    d = one(swap("final    theta", "final    thetta"))
    assert where(d) == ("E-unknown-name", 40, 14) and d.help == "did you mean 'theta'?"


def test_minimize_energy_needs_capacitance():
    d = one(swap("    capacitance 1 nF\n    leakage", "    leakage"))
    assert where(d) == ("E-missing-field", 41, 5)
    assert d.help == "give the actuator a capacitance (e.g. `capacitance 1 nF`) or use `minimize switches`"


def test_negative_tolerance_and_duplicate_final():
    src = swap("+- 50 rad/s", "+- 0 rad/s").replace("    minimize", "    final theta 0 rad +- 1 rad\n    minimize")
    found = diags(src)
    assert [where(d) for d in found] == [("E-sign", 41, 31), ("E-duplicate", 42, 5)]


def test_mixed_forms_and_duplicate_field():
    src = swap("    capacitance 1 nF\n    leakage", "    transfer 1/(s+1)\n    gain 1 N*m/V\n    leakage")
    found = diags(src)
    assert [where(d) for d in found] == [("E-actuator-form", 7, 5), ("E-duplicate", 8, 5)]


def test_circuit_errors():
    src = swap("level on  20 V", "level on  30 V").replace("on  -> off  drain", "on -> off dran")
    found = diags(src)
    assert [where(d) for d in found] == [("E-level", 29, 15), ("E-unknown-name", 31, 15)]
    assert found[1].expected == "one of: charge, drain, transfer, return" and found[1].help == "did you mean 'drain'?"


def test_discrete_shape_errors():
    found = diags(swap("B      [1.273e-4, 2.527]", "B      [1.273e-4, 2.527, 1]"))
    assert [where(d) for d in found] == [("E-matrix", 21, 12)]
    found = diags(swap("[-270.343, 0.955]]", "[-270.343]]"))
    assert [where(d) for d in found] == [("E-matrix", 20, 32)]


def test_many_semantic_errors_are_reported_together():
    src = (swap("actuator leg\n", "actuator lge\n").replace("3.2e-6 N*m/rad", "3.2e-6 N*m/s")
           .replace("3 GOhm", "3 GOhn").replace("horizon  2 ms", "horizon  0 ms"))
    codes = [d.code for d in diags(src)]
    assert codes == ["E-dimension", "E-unit", "E-unknown-name", "E-horizon"]


def test_rendered_diagnostic():
    src = swap("actuator leg\n", "actuator lge\n")
    text = render(one(src), src)
    assert text.splitlines()[0] == "bad.pzs:35:14: error[E-unknown-name]: unknown actuator 'lge'"
    assert "^^^" in text and "= help: did you mean 'leg'?" in text


def test_duplicate_block_name():
    d = one(BRIEF + "\ncircuit onoff { supply 1 V level a 0 V level b 1 V a -> b charge }\n")
    assert where(d) == ("E-duplicate", 45, 9)


def test_a_diagnostic_without_a_position_shows_no_made_up_location():
    from pzc.diagnostics import Diagnostic, Span, render

    assert render(Diagnostic("E-unsupported", "no spec given")).startswith("pzc: error[E-unsupported]: no spec given")
    at_file = Diagnostic("E-unknown-name", "no task named 'x'", Span("a.pzs", 0, 0, 0, 0))
    assert render(at_file, "task t {}").split("\n")[0] == "a.pzs: error[E-unknown-name]: no task named 'x'"

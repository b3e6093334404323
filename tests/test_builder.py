"""The Python builder (pzc.builder, docs/python.md): a spec built in Python is the spec
parsed from text (identical IR text), mixes with a .pzs file, and reports the
analyser's diagnostics at the Python argument that wrote the bad value."""
from __future__ import annotations

import inspect
import linecache

import pytest

import pzc
from pzc.ir.text import to_text
from tests.conftest import EXAMPLES


def ir_text(spec, task: str) -> str:
    return to_text(pzc.build(spec, task).lowered.ir)


def this_line() -> int:
    return inspect.currentframe().f_back.f_lineno


def leg(name="leg", **extra):
    return pzc.Actuator(name, inertia="1.4e-12 kg*m^2", damping="2.7e-10 N*m*s/rad",
                        stiffness="4.4e-6 N*m/rad", gain="2.8e-8 N*m/V", capacitance="1 nF", **extra)


ONOFF = dict(supply="20 V", levels={"off": "0 V", "on": "20 V"},
             edges=[("off", "on", "charge"), ("on", "off", "drain")])


def test_brief_built_in_python_has_the_ir_of_the_file():
    actuator = pzc.Actuator("leg", inertia="1.4e-12 kg*m^2", damping="3.4e-11 N*m*s/rad",
                            stiffness="3.2e-6 N*m/rad", gain="8e-8 N*m/V", capacitance="1 nF",
                            leakage="3 GOhm")
    task = pzc.Task("step", actuator="leg", circuit="onoff", sample="0.1 ms", horizon="2 ms",
                    start={"theta": "0 rad", "omega": "0 rad/s"},
                    final={"theta": ("0.3 rad", "0.03 rad"), "omega": "0 rad/s +- 50 rad/s"},
                    minimize="energy")
    built, parsed = pzc.spec(actuator, pzc.Circuit("onoff", **ONOFF), task), pzc.load(EXAMPLES / "brief.pzs")
    assert ir_text(built, "step") == ir_text(parsed, "step")
    for part in ("actuators", "circuits", "tasks"):  # the same semantic model, positions aside
        assert without_spans(getattr(built, part)) == {k: v for k, v in without_spans(getattr(parsed, part)).items()
                                                       if k in getattr(built, part)}


def test_circuit_with_continuous_state_built_in_python_has_the_ir_of_the_file():
    """recovery_dynamic.pzs's Case-2 circuit (nodes, modes, eq 3.20 objective)."""
    recovery = pzc.Circuit(
        "recovery", supply="20 V", inductance="200 nH", resistance="2 Ohm", nodes={"u": None, "us": "1 nF"},
        modes={"w1": ("charge", {"u": "supply", "us": "0 V"}), "w2": ("drain", {"u": "0 V", "us": "0 V"}),
               "w3": ("recover", ["exchange u us"]), "w4": ("drain", {"us": "0 V"}), "w5": "hold",
               "w6": ("charge", {"u": "supply"}), "w7": ("drain", {"u": "0 V"})},
        initial="w2")
    dynamic = pzc.Task("dynamic", actuator="leg", circuit="recovery", sample="0.1 ms", horizon="2 ms",
                       final={"theta": "0.14 rad +- 0.001 rad", "omega": "0 rad/s +- 1 rad/s"},
                       maximize="final us", limit={"charges": 1}, energy="quadratic")
    built = pzc.spec(leg(), recovery, dynamic)
    assert ir_text(built, "dynamic") == ir_text(pzc.load(EXAMPLES / "recovery_dynamic.pzs"), "dynamic")


def test_transfer_actuator_with_pint_quantities_has_the_ir_of_the_file():
    from pzc.semantic.units import ureg

    bimorph = pzc.Actuator("bimorph", transfer="64151 / (s^2 + 14*s + 40350)", output="V",
                           capacitance=1 * ureg.nF)
    volts = pzc.Task("volts", actuator="bimorph", circuit="onoff", sample=1 * ureg.ms, horizon="20 ms",
                     final={"y": ("0.5 V", 0.1 * ureg.V)}, minimize="energy")
    built = pzc.spec(bimorph, pzc.Circuit("onoff", **ONOFF), volts)
    assert ir_text(built, "volts") == ir_text(pzc.load(EXAMPLES / "bimorph.pzs"), "volts")


def test_built_actuator_mixes_with_circuits_and_tasks_of_a_file(tmp_path):
    text = (EXAMPLES / "recovery_dynamic.pzs").read_text()
    file_part = text[text.index("circuit recovery"):]  # the file without its actuators
    path = tmp_path / "circuits.pzs"
    path.write_text(file_part)
    built = pzc.spec(leg(), leg("leg_leaky", leakage="3 GOhm"), path)
    reference = pzc.load(EXAMPLES / "recovery_dynamic.pzs")
    assert sorted(built.tasks) == sorted(reference.tasks)
    for task in ("dynamic", "onoff"):
        assert ir_text(built, task) == ir_text(reference, task)


def test_built_spec_compiles_like_a_loaded_one():
    spec = pzc.spec(leg(), pzc.Circuit("onoff", **ONOFF),
                    pzc.Task("t", actuator="leg", circuit="onoff", sample="0.1 ms", horizon="2 ms",
                             final={"theta": "0.14 rad +- 0.001 rad", "omega": "0 rad/s +- 1 rad/s"},
                             minimize="energy"))
    result = pzc.compile(spec, "t")
    assert result.status == "optimal"


def test_to_pzs_prints_the_block_the_parser_reads():
    assert pzc.Circuit("onoff", **ONOFF).to_pzs() == (
        "circuit onoff {\n    supply 20 V\n    level off 0 V\n    level on 20 V\n"
        "    off -> on charge\n    on -> off drain\n}\n")


def test_wrong_unit_is_positioned_at_the_python_argument():
    line = this_line() + 1
    bad = pzc.Actuator("bad", transfer="1 / (s + 1)", output="V", leakage="3 GV")
    with pytest.raises(pzc.PzcError) as err:
        pzc.spec(bad)
    d = err.value.first
    assert d.code.value == "E-dimension" and "leakage" in d.message
    assert (d.span.file, d.span.line, d.text) == (__file__, line, "GV")  # the text a file's error has
    assert linecache.getline(__file__, line)[d.span.column - 1:].startswith('"3 GV")')


def test_unknown_name_is_positioned_at_the_python_argument_with_a_suggestion():
    line = this_line() + 1
    task = pzc.Task("t", actuator="legg", circuit="onoff", sample="0.1 ms", steps=3,
                    final={"theta": "0 rad +- 1 rad"}, minimize="energy")
    with pytest.raises(pzc.PzcError) as err:
        pzc.spec(leg(), pzc.Circuit("onoff", **ONOFF), task)
    (d,) = err.value.diagnostics
    assert d.code.value == "E-unknown-name" and "legg" in d.message and "did you mean 'leg'" in d.help
    assert (d.span.file, d.span.line, d.text) == (__file__, line, '"legg"')


def test_syntax_error_in_a_field_names_the_argument_and_the_block():
    line = this_line() + 1
    circuit = pzc.Circuit("c", supply="20 V", levels={"off": "0 V", "on": "20 V V V"})
    with pytest.raises(pzc.PzcError) as err:
        circuit.syntax()
    d = err.value.first
    assert d.code.value == "E-syntax" and "`level on 20 V V V` of circuit 'c'" in d.message
    assert (d.span.file, d.span.line, d.text) == (__file__, line, '"20 V V V"')  # the dict item


def test_syntax_error_in_a_name_is_at_the_name_argument():
    line = this_line() + 1
    circuit = pzc.Circuit("two words", supply="20 V")
    with pytest.raises(pzc.PzcError) as err:
        pzc.spec(circuit)
    d = err.value.first
    assert d.code.value == "E-syntax" and "the name of circuit 'two words'" in d.message
    assert (d.span.line, d.text) == (line, '"two words"')


def test_duplicate_across_python_and_file_is_reported(tmp_path):
    with pytest.raises(pzc.PzcError) as err:
        pzc.spec(pzc.Actuator("bimorph", transfer="1 / (s + 1)", output="V"), EXAMPLES / "bimorph.pzs")
    assert any("declared twice" in d.message for d in err.value.diagnostics)


def test_a_value_the_builder_cannot_write_is_an_api_argument_error():
    with pytest.raises(pzc.PzcError) as err:
        pzc.Circuit("c", supply=object()).syntax()
    assert err.value.first.code.value == "E-api-argument" and "supply" in err.value.first.message


def test_every_code_block_of_docs_python_md_runs(monkeypatch):
    """docs/python.md's examples run as written, from the repository root."""
    import re

    from tests.conftest import ROOT

    pytest.importorskip("control", reason="the python-control example needs the optional extra")
    monkeypatch.chdir(ROOT)
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "python.md").read_text(), re.S)
    assert len(blocks) == 3
    for i, block in enumerate(blocks):
        exec(compile(block, f"docs/python.md, block {i + 1}", "exec"), {})


def test_a_bad_spec_gets_the_same_diagnostics_built_as_parsed():
    """Code, message, expected and help agree; only the positions differ (file vs script)."""
    text = ("actuator a {\n transfer 1 / (s + 1)\n output V\n capacitance -1 nF\n leakage 3 V\n}\n"
            "circuit c {\n supply 20 V\n level off 0 V\n off -> on charge\n}\n")
    built = (pzc.Actuator("a", transfer="1 / (s + 1)", output="V", capacitance="-1 nF", leakage="3 V"),
             pzc.Circuit("c", supply="20 V", levels={"off": "0 V"}, edges=[("off", "on", "charge")]))

    def diagnostics(make):
        with pytest.raises(pzc.PzcError) as err:
            make()
        return sorted((d.code.value, d.message, d.expected, d.help) for d in err.value.diagnostics)

    parsed = diagnostics(lambda: pzc.loads(text, "bad.pzs"))
    assert len(parsed) >= 3
    assert diagnostics(lambda: pzc.spec(*built)) == parsed


def test_quantities_of_any_pint_registry_are_written_in_the_language_units():
    import pint

    from pzc.builder.render import text

    ureg = pint.UnitRegistry()
    assert [text(q) for q in (1 * ureg.nF, 3 * ureg.gigaohm, 2 * ureg.microsecond, 2 * ureg.rad / ureg.s)] == \
        ["1 nF", "3 GOhm", "2 us", "2 rad/s"]


def without_spans(value):
    """A semantic model value as plain data, every Span blanked (positions differ)."""
    from dataclasses import fields, is_dataclass

    from pzc.diagnostics import Span

    if isinstance(value, Span):
        return "<span>"
    if is_dataclass(value):
        return {f.name: without_spans(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, (tuple, list)):
        return [without_spans(v) for v in value]
    if isinstance(value, dict):
        return {k: without_spans(v) for k, v in value.items()}
    return value


def test_power_blocks_built_in_python_are_the_parsed_ones():
    thesis = pzc.Power("thesis", storage="1 uF", window=("18.2 V", "19.6 V"), loss="600 nJ", load="1 nF",
                       light="200 lux", solar={"cells": 32, "area": "289 mm^2"},
                       battery={"voltage": "3.8 V", "resistance": "1 kOhm", "mass": "10 mg",
                                "density": "200 W*h/kg"},
                       converter="20 %", gait={"chargings": 3, "step": "1 mm"})
    sharing = pzc.Power("sharing", storage="1 uF", window="18 V .. 19 V", loss="600 nJ", load="1 nF")
    implied = pzc.Power("implied", storage="1 uF", window="18 V .. 19 V", loss="600 nJ",
                        battery="capacity 50 uA*h, voltage 3.8 V, resistance 1 kOhm, power 385 mW",
                        converter="20 %")
    built, parsed = pzc.spec(thesis, sharing, implied), pzc.load(EXAMPLES / "power.pzs")
    assert without_spans(built.powers) == without_spans(parsed.powers)

"""Every field of the language reaches the model (issue 11, item 5: never ignore a field).

The list of fields is read from the grammar (``pzc/grammar/pzs.lark``: the keyword
alternatives of each block's field rule) and from the semantic model's tables of named
settings (``solar cells 32``, ``robust samples 50``), so a new field that is not in
:data:`AUDIT` fails ``test_every_field_of_the_grammar_is_audited``. For each field the
audit names where it reaches the model and gives a perturbation: the spec text is
changed in that field alone, the command runs in-process with ``--json``, and its
answer (timings removed) must change — or the command must refuse with the message.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

from pzc import cli
from pzc.semantic import model
from pzc.semantic.power import GROUPS

GRAMMAR = Path(__file__).resolve().parent.parent / "pzc" / "grammar" / "pzs.lark"
BLOCKS = {"actuator": "act_field", "circuit": "circ_field", "task": "task_field",
          "power": "power_field", "gait": "gait_field"}

SPEC = """
actuator leg {
    inertia     1.4e-12 kg*m^2
    damping     3.4e-11 N*m*s/rad
    stiffness   3.2e-6 N*m/rad
    gain        8e-8 N*m/V
    capacitance 1 nF
    leakage     3 GOhm
}
actuator tf {
    transfer    64151 / (s^2 + 14*s + 40350)
    output      V
    capacitance 1 nF
}
actuator dj {
    A      [[0.984, 9.795e-5], [-270.343, 0.955]]
    B      [1.273e-4, 2.527]
    sample 0.1 ms
    states theta rad, omega rad/s
    capacitance 1 nF
}
actuator unsure {
    inertia     1.4e-12 kg*m^2
    damping     3.4e-11 N*m*s/rad
    stiffness   3.2e-6 N*m/rad +- 5 %
    gain        8e-8 N*m/V
    capacitance 1 nF
}
actuator leg2 {
    inertia     1.4e-12 kg*m^2
    damping     2.7e-10 N*m*s/rad
    stiffness   4.4e-6 N*m/rad
    gain        2.8e-8 N*m/V
    capacitance 1 nF
    leakage     2 MOhm
}
circuit onoff {
    supply 20 V
    level off 0 V
    level on  20 V
    off -> on   charge
    on  -> off  drain
}
circuit computed {
    supply     20 V
    storage    1 nF
    inductance 1 mH
    resistance 354.3 Ohm
    diode      0 V
    level off 0 V
    level on  20 V
    level i1  after transfer from on
    off -> on  charge
    on  -> off drain
    on  -> i1  transfer
    i1  -> off drain
    i1  -> on  charge
}
circuit recovery {
    supply     20 V
    inductance 200 nH
    resistance 2 Ohm
    diode      0 V
    node u
    node us 1 nF
    mode w1 charge  { u = supply, us = 0 V }
    mode w2 drain   { u = 0 V,    us = 0 V }
    mode w3 recover { exchange u us }
    mode w5 hold    { }
    mode w7 drain   { u = 0 V }
    initial w2
}
task step {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  2 ms
    start    theta 0 rad
    final    theta 0.3 rad +- 0.03 rad
    final    omega 0 rad/s +- 50 rad/s
    minimize energy
    family   { theta -0.001 .. 0.001 rad; omega -1 .. 1 rad/s }
}
task levels {
    actuator leg
    circuit  computed
    sample   0.1 ms
    horizon  2 ms
    final    theta 0.2 rad +- 0.01 rad
    final    omega 0 rad/s +- 50 rad/s
    minimize energy
    energy   drawn
}
task tfv {
    actuator tf
    circuit  onoff
    sample   1 ms
    horizon  20 ms
    final    y 0.5 V +- 0.1 V
    minimize energy
}
task disc {
    actuator dj
    circuit  onoff
    steps    20
    final    theta 0.1 rad +- 0.02 rad
    final    omega 0 rad/s +- 60 rad/s
    minimize energy
}
task store {
    actuator leg2
    circuit  recovery
    sample   0.1 ms
    horizon  1 ms
    final    theta 0.06 rad +- 0.005 rad
    final    omega 0 rad/s +- 40 rad/s
    maximize final us
    limit    charges 1
}
task settle {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  1 ms
    final    theta 0.15 rad
    final    omega 0 rad/s
    weight   theta 2.2857e6 s^-2
    limit    charges 1
    minimize error
}
task noisy {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    steps    6
    final    theta 0.05 rad +- 0.02 rad
    final    omega 0 rad/s +- 200 rad/s
    minimize energy
    disturbance offset 1 V
    disturbance noise theta 0.001 rad
    disturbance seed 3
}
task sense {
    actuator dj
    circuit  onoff
    steps    8
    start    theta 0 rad +- 0.01 rad, omega 0 rad/s +- 10 rad/s
    final    theta 0.05 rad
    final    omega 0 rad/s
    weight   theta 5.3141e4 s^-2
    minimize error
    disturbance noise input 3.1623 V
    disturbance seed 1
    sensor   theta 0.01 rad
    measurements 2
    updates  1
    delay    1
    montecarlo 200
}
task sure {
    actuator unsure
    circuit  onoff
    sample   0.1 ms
    horizon  1 ms
    final    theta 0.1 rad +- 0.02 rad
    minimize energy
    robust   starts 2, samples 30, seed 0, iterations 4
}
power pw {
    storage   1 uF
    window    18.2 V .. 19.6 V
    loss      600 nJ
    load      1 nF
    light     200 lux
    solar     cells 32, area 289 mm^2
    battery   voltage 3.8 V, resistance 1 kOhm, mass 10 mg, density 200 W*h/kg, power 1 mW
    converter 20 %
    gait      chargings 3, step 1 mm
}
gait walk {
    power  pw
    rate   2 Hz
    length 1 mm
    move   step, step
}
"""

COMPILE = ["compile", "{spec}", "--backend", "enumerate", "--json", "--task"]


@dataclass(frozen=True)
class Probe:
    """Change ``old`` to ``new`` in SPEC; the answer of ``argv`` must change, or when
    ``refused`` is given the command must exit with 2 and say it."""

    reaches: str  # where the field enters the model
    argv: tuple
    old: str
    new: str
    refused: str = ""
    slow: bool = False
    prep: tuple = ()  # (old, new) applied to both texts first (e.g. drop `area` for `shunt`)


def compile_probe(reaches, task, old, new, **kw) -> Probe:
    return Probe(reaches, tuple(COMPILE + [task]), old, new, **kw)


SIM = ("simulate", "{spec}", "--task", "noisy", "--json")
SCHED = ("schedule", "{spec}", "--task", "sense", "--json")
POWER = ("power", "{spec}", "--name", "pw", "--json")
GAIT = ("gait", "{spec}", "--name", "walk", "--backend", "enumerate", "--json")
ROBUST = ("compile", "{spec}", "--backend", "highs", "--json", "--task", "sure")


def power_probe(key, old, new):
    return Probe(f"semantic_power -> model.PowerSystem.{key} -> analysis.power", POWER, old, new)


AUDIT: dict[tuple[str, str], tuple[Probe, ...]] = {
    # ---- actuator
    **{("actuator", f): (compile_probe(f"model.PhysicalActuator.{f} -> discretize.plant_for (eq 2.1)",
                                       "step", old, new),)
       for f, old, new in [("inertia", "inertia     1.4e-12", "inertia     1.6e-12"),
                           ("damping", "damping     3.4e-11", "damping     3.4e-10"),
                           ("stiffness", "stiffness   3.2e-6 N*m/rad\n    gain        8e-8",
                            "stiffness   3.0e-6 N*m/rad\n    gain        8e-8"),
                           ("gain", "gain        8e-8", "gain        9e-8")]},
    ("actuator", "capacitance"): (
        compile_probe("Electrical.capacitance -> automaton.charge_energy / SwitchedTask.capacitances",
                      "step", "capacitance 1 nF\n    leakage     3 GOhm", "capacitance 2 nF\n    leakage     3 GOhm"),),
    ("actuator", "leakage"): (
        compile_probe("Electrical.leakage -> automaton.hold_energy (eq 2.6)", "step",
                      "leakage     3 GOhm", "leakage     2 MOhm"),
        compile_probe("Electrical.leakage -> mode_build.leakage_effects (decay, eq 3.13)", "store",
                      "leakage     2 MOhm", "leakage     1 MOhm")),
    ("actuator", "transfer"): (
        compile_probe("semantic.rational -> discretize (eqs 2.15, 2.16)", "tfv", "64151 /", "60000 /"),),
    ("actuator", "output"): (
        compile_probe("TransferActuator.output -> signal units", "tfv", "output      V", "output      mV"),),
    ("actuator", "A"): (compile_probe("DiscreteActuator.A -> DiscretePlant.A", "disc",
                                      "[[0.984, 9.795e-5]", "[[0.985, 9.795e-5]"),),
    ("actuator", "B"): (compile_probe("DiscreteActuator.B -> DiscretePlant.B", "disc",
                                      "B      [1.273e-4, 2.527]", "B      [1.4e-4, 2.8]"),),
    ("actuator", "sample"): (compile_probe("DiscreteActuator.sample -> the task's default sample",
                                           "disc", "sample 0.1 ms\n    states", "sample 0.2 ms\n    states"),),
    ("actuator", "states"): (compile_probe("DiscreteActuator.states -> signal names", "disc",
                                           "states theta rad, omega rad/s\n    capacitance 1 nF\n}\nactuator unsure",
                                           "states theta rad, omega rad/s\n    capacitance 1 nF\n}\nactuator unsure"
                                           .replace("omega rad/s\n", "omega rad\n"),
                                           refused="final omega"),),
    # ---- circuit
    ("circuit", "supply"): (compile_probe("Circuit.supply -> charge energy C·Vs·Δu", "step",
                                          "supply 20 V\n    level off", "supply 25 V\n    level off"),),
    ("circuit", "storage"): (compile_probe("Components.storage -> automaton.level_voltages (eqs 3.6-3.9)",
                                           "levels", "storage    1 nF", "storage    2 nF"),),
    ("circuit", "inductance"): (compile_probe("Components.inductance -> RecoveryLoop.mu", "levels",
                                              "inductance 1 mH", "inductance 2 mH"),),
    ("circuit", "resistance"): (compile_probe("Components.resistance -> RecoveryLoop.mu", "levels",
                                              "resistance 354.3 Ohm", "resistance 200 Ohm"),),
    ("circuit", "diode"): (compile_probe("Components.diode -> RecoveryLoop / mode guards", "levels",
                                         "diode      0 V\n    level", "diode      1 V\n    level"),
                           compile_probe("Components.diode -> mode guard G c <= h", "store",
                                         "diode      0 V\n    node", "diode      2 V\n    node")),
    ("circuit", "level"): (compile_probe("Level.voltage -> automaton nodes", "step",
                                         "level on  20 V\n    off -> on   charge",
                                         "level on  18 V\n    off -> on   charge"),
                           compile_probe("computed Level -> level_voltages", "levels",
                                         "level i1  after transfer from on\n",
                                         "level i1  after transfer from on\n    level i2  after return from i1\n"
                                         "    i1 -> i2 return\n    i2 -> on charge\n")),
    ("circuit", "edge"): (compile_probe("Edge -> automaton edges", "levels",
                                        "    i1  -> on  charge\n", ""),),
    ("circuit", "initial"): (compile_probe("Circuit.initial -> the level before step 0", "step",
                                           "on  -> off  drain\n}", "on  -> off  drain\n    initial on\n}"),),
    ("circuit", "node"): (compile_probe("ModeCircuit.nodes -> SwitchedTask.capacitances", "store",
                                        "node us 1 nF", "node us 3 nF"),),
    ("circuit", "mode"): (compile_probe("ModeDef -> mode_build.compile_mode (eqs 3.16-3.17)", "store",
                                        "mode w3 recover { exchange u us }",
                                        "mode w3 recover { u = 0.5 * u + 0.5 * us, us = 0.5 * u + 0.5 * us }"),),
    ("circuit", "next"): (compile_probe("ModeCircuit.successors -> mode_graph", "store",
                                        "initial w2\n", "initial w2\n    next w1 -> w2, w7\n"),),
    # ---- task
    ("task", "circuit"): (compile_probe("Task.circuit -> the automaton", "step",
                                        "circuit  onoff\n    sample   0.1 ms\n    horizon  2 ms\n    start",
                                        "circuit  computed\n    sample   0.1 ms\n    horizon  2 ms\n    start"),),
    ("task", "actuator"): (compile_probe("Task.actuator -> the plant", "step",
                                         "actuator leg\n    circuit  onoff\n    sample   0.1 ms\n    horizon  2 ms\n    start",
                                         "actuator unsure\n    circuit  onoff\n    sample   0.1 ms\n    horizon  2 ms\n    start"),),
    ("task", "horizon"): (compile_probe("Task.steps = horizon / sample", "step",
                                        "horizon  2 ms\n    start", "horizon  1.8 ms\n    start"),),
    ("task", "sample"): (compile_probe("Task.sample -> ZOH discretisation", "step",
                                       "sample   0.1 ms\n    horizon  2 ms\n    start",
                                       "sample   0.2 ms\n    horizon  2 ms\n    start"),),
    ("task", "steps"): (compile_probe("Task.steps", "disc", "steps    20", "steps    22"),),
    ("task", "start"): (compile_probe("Task.start -> x0", "step", "start    theta 0 rad", "start    theta 0.05 rad"),),
    ("task", "final"): (compile_probe("Task.final -> FinalRow boxes", "step",
                                      "final    theta 0.3 rad +- 0.03 rad", "final    theta 0.25 rad +- 0.03 rad"),),
    ("task", "minimize"): (compile_probe("Task.objective", "step", "minimize energy\n    family",
                                         "minimize switches\n    family"),),
    ("task", "minimize final"): (compile_probe("Task.objective node (eq 3.20)", "store",
                                               "maximize final us", "minimize final us"),),
    ("task", "maximize final"): (compile_probe("Task.objective node (eq 3.20)", "store",
                                               "maximize final us", "maximize final u"),),
    ("task", "limit"): (compile_probe("Task.charge_limit (eq 3.21)", "store", "limit    charges 1\n}\ntask settle",
                                      "limit    charges 0\n}\ntask settle"),),
    ("task", "energy"): (compile_probe("Task.energy -> charge_energy convention (eq 3.12)", "levels",
                                       "energy   drawn", "energy   quadratic"),),
    ("task", "weight"): (compile_probe("FinalRow.weight (eq 2.9)", "settle", "weight   theta 2.2857e6",
                                       "weight   theta 1e5"),),
    ("task", "disturbance offset"): (Probe("Disturbance.offset -> receding loop plant input", SIM,
                                           "disturbance offset 1 V", "disturbance offset -1 V"),),
    ("task", "disturbance noise"): (Probe("Disturbance.noise -> receding loop process noise", SIM,
                                          "disturbance noise theta 0.001 rad", "disturbance noise theta 0.003 rad"),
                                    Probe("SensingTask noise input (eq 4.1)", SCHED,
                                          "disturbance noise input 3.1623 V", "disturbance noise input 7 V")),
    ("task", "disturbance seed"): (Probe("Disturbance.seed -> noise draws", SIM,
                                         "disturbance seed 3", "disturbance seed 4"),),
    ("task", "sensor"): (Probe("SensingTask.sensors (C, R)", SCHED, "sensor   theta 0.01 rad",
                               "sensor   theta 0.03 rad"),),
    ("task", "measurements"): (Probe("SensingTask.measurements", SCHED, "measurements 2", "measurements 1"),),
    ("task", "updates"): (Probe("SensingTask.updates", SCHED, "updates  1", "updates  2"),),
    ("task", "delay"): (Probe("SensingTask.delay", SCHED, "delay    1", "delay    2"),),
    ("task", "montecarlo"): (Probe("SensingTask.montecarlo", SCHED, "montecarlo 200", "montecarlo 300"),),
    ("task", "family {"): (Probe("Task.family -> codegen.family.state_box (the law's box)", ("check", "{spec}"),
                                "family   { theta -0.001 .. 0.001", "family   { theta 0.001 .. -0.001",
                                refused="is empty"),),
    ("task", "robust"): (Probe("Task.robust -> analysis.robust_compile (Fig 2.8)", ROBUST,
                               "robust   starts 2, samples 30, seed 0, iterations 4", "", slow=True),),
    # ---- power
    ("power", "storage"): (power_probe("storage", "storage   1 uF", "storage   2 uF"),),
    ("power", "loss"): (power_probe("loss", "loss      600 nJ", "loss      300 nJ"),),
    ("power", "load"): (power_probe("load", "load      1 nF", "load      2 nF"),),
    ("power", "light"): (power_probe("light", "light     200 lux", "light     300 lux"),),
    ("power", "window"): (power_probe("window", "window    18.2 V .. 19.6 V", "window    18 V .. 19.6 V"),),
    ("power", "converter"): (power_probe("converter", "converter 20 %", "converter 30 %"),
                             Probe("refused without a battery", POWER, "    battery   voltage 3.8 V, "
                                   "resistance 1 kOhm, mass 10 mg, density 200 W*h/kg, power 1 mW\n    "
                                   "converter 20 %\n    gait      chargings 3, step 1 mm\n",
                                   "    converter 20 %\n", refused="has a converter but no battery")),
    ("power", "solar"): (power_probe("solar", "cells 32", "cells 30"),
                         Probe("refused without a light level", POWER, "    light     200 lux\n", "",
                               refused="has a solar array but no light level"),
                         Probe("area refused with the currents it scales", POWER, "area 289 mm^2",
                               "area 289 mm^2, photocurrent 5 nA/lx",
                               refused="but photocurrent is given, which would replace what it scales")),
    ("power", "battery"): (power_probe("battery", "voltage 3.8 V", "voltage 3.6 V"),
                           Probe("mass refused without density", POWER, ", density 200 W*h/kg", "",
                                 refused="battery mass without its density")),
    ("power", "gait"): (power_probe("gait", "chargings 3", "chargings 4"),
                        Probe("refused without battery mass and density", POWER,
                              "mass 10 mg, density 200 W*h/kg, ", "",
                              refused="has a gait line but no battery mass and density")),
    # ---- gait
    ("gait", "power"): (Probe("Gait.power -> gait_report", GAIT, "gait walk {\n    power  pw",
                              "gait walk {\n    power  pw2", refused="no power block named 'pw2'"),),
    ("gait", "rate"): (Probe("Gait.rate -> chargings per second", GAIT, "rate   2 Hz", "rate   20 Hz"),),
    ("gait", "length"): (Probe("Gait.length -> distance per step", GAIT, "length 1 mm", "length 2 mm"),),
    ("gait", "move"): (Probe("Gait.moves -> the tasks solved per step", GAIT, "move   step, step",
                             "move   step"),),
}

# named settings inside a field (from the semantic model's tables)
_SOLAR = "cells 32, area 289 mm^2"
_BATTERY = "power 1 mW"
SETTINGS = {("power", "solar"): {
    "cells": ("cells 32", "cells 31"), "area": ("area 289 mm^2", "area 300 mm^2"),
    **{name: ("cells 32", f"cells 32, {value}") for name, value in [
        ("ideality", "ideality 1.08"), ("saturation", "saturation 2e-17 A"),
        ("photocurrent", "photocurrent 6 nA/lx"), ("shunt", "shunt 100 MOhm"),
        ("series", "series 1 kOhm"), ("temperature", "temperature 290 K"),
        ("exponent", "exponent 1.02")]}},
    ("power", "battery"): {
    "voltage": ("voltage 3.8 V", "voltage 3.6 V"), "resistance": ("resistance 1 kOhm", "resistance 2 kOhm"),
    "mass": ("mass 10 mg", "mass 20 mg"), "density": ("density 200 W*h/kg", "density 100 W*h/kg"),
    "capacity": (_BATTERY, _BATTERY + ", capacity 60 uA*h"), "power": ("power 1 mW", "power 2 mW")},
    ("power", "gait"): {"chargings": ("chargings 3", "chargings 4"), "step": ("step 1 mm", "step 2 mm")},
    ("task", "robust"): {s: (f"{s} {v}", f"{s} {w}") for s, v, w in
                         [("starts", 2, 3), ("samples", 30, 40), ("seed", 0, 5), ("iterations", 4, 1)]},
}


def grammar_fields() -> set[tuple[str, str]]:
    """(block, field keyword) for every alternative of each block's field rule."""
    text = GRAMMAR.read_text()
    rules = {}
    for m in re.finditer(r"^[?!]?(\w+)\s*:(.*?)(?=^[?!]?\w+\s*:|\Z)", text, re.M | re.S):
        body = re.sub(r"//[^\n]*", "", m.group(2))
        rules[m.group(1)] = [a.strip() for a in re.split(r"^\s*\||(?<=\S)\s+\|\s+", body, flags=re.M)
                             if a.strip()]
    out = set()
    for block, rule in BLOCKS.items():
        for name in re.findall(r"\w+", " ".join(rules[rule])):
            for alt in rules.get(name, []):
                out |= {(block, kw) for kw in _keywords(alt, rules, name)}
    return out


def _keywords(alt: str, rules: dict, rule: str) -> set[str]:
    """The keyword(s) that start an alternative: the literals of a ``*_key`` rule, the
    leading literals (``disturbance offset``, ``minimize final``), else the rule's name
    (``edge_field: NAME "->" NAME NAME`` is the field ``edge``)."""
    alt = re.sub(r"\s->\s*\w+\s*$", "", alt)
    first = alt.split()[0]
    if first.endswith("_key"):
        return set(re.findall(r'"([^"]+)"', " ".join(rules[first])))
    lits = []
    for tok in alt.split():
        if not tok.startswith('"'):
            break
        lits.append(tok.strip('"'))
    return {" ".join(lits)} if lits else {rule.removesuffix("_field")}


def settings_fields() -> set[tuple[str, str, str]]:
    out = {("power", g, s) for g, names in GROUPS.items() for s in names}
    return out | {("task", "robust", s) for s in model.ROBUST_SETTINGS}


def test_every_field_of_the_grammar_is_audited():
    fields = grammar_fields()
    assert {("actuator", "leakage"), ("circuit", "mode"), ("task", "disturbance offset"),
            ("power", "solar"), ("gait", "move")} <= fields  # the reader works
    assert fields - set(AUDIT) == set(), "fields without an audit entry"
    assert set(AUDIT) - fields == set(), "audit entries for fields the grammar does not have"
    listed = {(b, f, s) for (b, f), names in SETTINGS.items() for s in names}
    assert settings_fields() == listed


def _answer(argv, text, tmp_path, capsys):
    path = tmp_path / "audit.pzs"
    path.write_text(text)
    code = cli.main([a.replace("{spec}", str(path)) for a in argv])
    out, err = capsys.readouterr()
    try:
        data = json.loads(out) if out.strip() else None
    except json.JSONDecodeError:
        data = out
    return code, _without_timings(data), err


def _without_timings(d):
    if isinstance(d, dict):
        return {k: _without_timings(v) for k, v in d.items()
                if not (k.endswith("_s") or k in ("timings", "plots", "spec", "file"))}
    if isinstance(d, list):
        return [_without_timings(v) for v in d]
    return d


def _probes():
    for (block, field), probes in AUDIT.items():
        for i, p in enumerate(probes):
            marks = [pytest.mark.slow] if p.slow else []
            yield pytest.param(p, id=f"{block}.{field.replace(' ', '_')}.{i}", marks=marks)
    for (block, field), names in SETTINGS.items():
        base = AUDIT[(block, field)][0]
        for name, (old, new) in names.items():
            prep = (_SOLAR, "cells 32") if name in ("photocurrent", "saturation", "shunt") else ()
            yield pytest.param(Probe(base.reaches + f" ({name})", base.argv, old, new, slow=base.slow,
                                     prep=prep),
                               id=f"{block}.{field}.{name}", marks=[pytest.mark.slow] if base.slow else [])


@pytest.mark.parametrize("probe", list(_probes()))
def test_changing_the_field_changes_the_answer(probe, tmp_path, capsys):
    text = SPEC.replace(*probe.prep, 1) if probe.prep else SPEC
    assert probe.old in text, f"the probe's text is not in the spec: {probe.old!r}"
    base = _answer(probe.argv, text, tmp_path, capsys)
    assert base[0] in (0, 1), base[2]
    changed = _answer(probe.argv, text.replace(probe.old, probe.new, 1), tmp_path, capsys)
    if probe.refused:
        assert changed[0] == 2 and probe.refused in changed[2], changed[2]
        assert re.search(r"audit\.pzs:\d+:\d+", changed[2]), changed[2]
        return
    assert changed[0] in (0, 1), changed[2]
    assert changed[1] != base[1], f"{probe.reaches}: the answer did not change"

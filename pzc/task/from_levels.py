"""Semantic task on a circuit with fixed levels -> :class:`pzc.task.switched.SwitchedTask`.

A level circuit (thesis Case 1) is a switched task whose modes are its levels: mode l
puts the actuator node at its level's voltage whatever came before (A_l = 0,
b_l = V_l). The automaton (:mod:`pzc.task.automaton`) gives the mode graph with the
supply energy of every edge (eq 2.5 in the drawn convention, or eq 3.12), the
chargings eq 3.21 counts and the holds against leakage (eq 2.6); all of it sits in the
edge constants and the modes' ``hold_J``, so the state part W of the energy is zero.

:func:`from_discrete`, :func:`as_discrete` and :func:`level_discrete_task` serve only
the API and report modules (pzc/api.py, pzc/report.py) that still hold the older
``DiscreteTask``; they go with it.
"""
from __future__ import annotations

import networkx as nx
import numpy as np

from pzc.semantic import model
from pzc.task.automaton import build_automaton
from pzc.task.discretize import plant_for
from pzc.task.plant import DiscretePlant, DiscreteTask, FinalRow, Scenario
from pzc.task.switched import Load, Mode, SwitchedTask

#: the circuit state of a level circuit: the actuator's voltage
ACTUATOR_NODE = "u"


def level_task(spec: model.Spec, task: model.Task) -> SwitchedTask:
    """Discretise the task's actuator and build its level automaton as a switched task:
    levels as constant modes on one node, the automaton's edge costs as the mode graph's."""
    act = spec.actuators[task.actuator]
    circuit = spec.circuits[task.circuit]
    plant = plant_for(act, task.sample)
    graph = build_automaton(circuit, act.electrical, task.sample, task.energy)
    final = tuple(FinalRow(plant.signal_index(f.signal), f.target, f.tolerance, f.span, f.weight)
                  for f in task.final)
    actuator = Load(act.name, plant, 0, initial_state(plant, task.start), final,
                    act.electrical.capacitance, act.electrical.leakage)
    return _switched(task.name, graph, tuple(lv.name for lv in circuit.levels), circuit.initial,
                     actuator, (), task.steps, task.objective.kind, task.charge_limit,
                     circuit.supply, circuit.name, task.energy, dict(task.spans))


def _switched(name, graph, levels, initial_level, actuator: Load, scenarios: tuple, steps,
              objective, charge_limit, supply, circuit, energy_convention, spans) -> SwitchedTask:
    """The switched task of a level automaton ``graph`` (node attributes ``voltage`` and
    ``hold_J``) driving ``actuator`` (and the robust ``scenarios``, loads on node 0)."""
    graph = nx.DiGraph(graph)
    modes = tuple(level_mode(lv, graph.nodes[lv]["voltage"], graph.nodes[lv]["hold_J"])
                  for lv in levels)
    c0 = np.array([graph.nodes[initial_level]["voltage"]], float)
    return SwitchedTask(
        name=name, node_names=(ACTUATOR_NODE,),
        capacitances=np.array([actuator.capacitance or 0.0]),  # no capacitance: no charging energy
        supply=supply, modes=modes, graph=graph, initial_mode=initial_level, c0=c0,
        loads=(actuator,) + scenarios, steps=steps, Ts=actuator.plant.Ts, objective=objective,
        energy_convention=energy_convention, charge_limit=charge_limit,
        circuit=circuit, spans=spans)


def level_discrete_task(spec: model.Spec, task: model.Task) -> DiscreteTask:
    """The older DiscreteTask of :func:`level_task`, for pzc/api.py only (goes with it)."""
    return as_discrete(level_task(spec, task))  # bridge: goes with DiscreteTask


def initial_state(plant: DiscretePlant, start: tuple) -> np.ndarray:
    """x(0) from the start values of the named signals (unnamed signals start at 0).

    When the signals do not determine the state (a transfer function with zeros),
    the start must be at rest: the semantic stage has no way to name the hidden modes.
    """
    values = np.zeros(len(plant.signal_names))
    for sv in start:  # model.StartValue of this plant's signals
        values[plant.signal_index(sv.signal)] = sv.value
    S = plant.S
    if S.shape[0] == S.shape[1]:
        return np.linalg.solve(S, values)
    if np.any(values != 0):
        raise ValueError("a transfer function with zeros can only start at rest")
    return np.zeros(plant.order)


def level_mode(name: str, voltage: float, hold_J: float) -> Mode:
    """Level ``name`` as a mode: c(k) = V whatever c(k-1) was (A = 0, b = V, no guard)."""
    return Mode(name, "level", np.zeros((1, 1)), np.array([float(voltage)]),
                np.zeros((0, 1)), np.zeros(0), hold_J=float(hold_J))


def from_discrete(d: DiscreteTask) -> SwitchedTask:
    """The switched task of an older DiscreteTask (robust scenarios as extra loads)."""
    actuator = Load(d.actuator, d.plant, 0, d.x0, d.final, d.capacitance, d.leakage)
    scenarios = tuple(Load(f"{d.actuator}#{s.label}", s.plant, 0, s.x0, d.final,
                           d.capacitance, d.leakage, scenario=s.label or f"w{j + 1}")
                      for j, s in enumerate(d.scenarios))
    return _switched(d.name, d.graph, d.levels, d.initial_level, actuator, scenarios, d.steps,
                     d.objective, d.charge_limit, d.supply, d.circuit, d.energy_convention,
                     dict(d.spans))


def as_discrete(t: SwitchedTask) -> DiscreteTask:
    """The older DiscreteTask of a finite-state switched task built by :func:`from_discrete`
    (for the code that has not moved to the switched task yet)."""
    assert t.is_finite_state and t.n_nodes == 1, f"task '{t.name}' is not a level task"
    actuator = t.actuators[0]
    scenarios = tuple(Scenario(ld.plant, ld.x0, ld.scenario) for ld in t.scenarios)
    return DiscreteTask(
        name=t.name, plant=actuator.plant, graph=t.graph, levels=t.mode_names,
        initial_level=t.initial_mode, steps=t.steps, x0=actuator.x0, final=actuator.final,
        objective=t.objective.value, charge_limit=t.charge_limit,
        capacitance=actuator.capacitance, leakage=actuator.leakage, supply=t.supply,
        actuator=actuator.name, circuit=t.circuit, energy_convention=t.energy_convention,
        scenarios=scenarios, spans=dict(t.spans))


def is_level_task(t: SwitchedTask) -> bool:  # bridge: goes with DiscreteTask
    """Was ``t`` built from a level circuit (:func:`level_task`: every mode a constant
    ``level`` mode), so that :func:`as_discrete` can take it? Not the same as
    ``is_finite_state``: a mode circuit with only charge and drain modes has A_m = 0
    too, but keeps its energy in the state part W and its mode graph has no level
    voltages, so until the two lowering chains merge it takes the circuit path."""
    return t.is_finite_state and all(m.kind == "level" for m in t.modes)

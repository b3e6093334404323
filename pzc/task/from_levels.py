"""Semantic task on a circuit with fixed levels -> :class:`pzc.task.switched.SwitchedTask`.

A level circuit (thesis Case 1) is a switched task whose modes are its levels: mode l
puts the actuator node at its level's voltage whatever came before (A_l = 0,
b_l = V_l). The automaton (:mod:`pzc.task.automaton`) gives the mode graph with the
supply energy of every edge (eq 2.5 in the drawn convention, or eq 3.12), the
chargings eq 3.21 counts and the holds against leakage (eq 2.6); all of it sits in the
edge constants and the modes' ``hold_J``, so the state part W of the energy is zero.
"""
from __future__ import annotations

import numpy as np

from pzc.semantic import model
from pzc.task.automaton import level_automaton
from pzc.task.discretize import plant_for
from pzc.task.plant import DiscretePlant, FinalRow
from pzc.task.switched import Load, Mode, SwitchedTask

#: the circuit state of a level circuit: the actuator's voltage
ACTUATOR_NODE = "u"


def level_task(spec: model.Spec, task: model.Task) -> SwitchedTask:
    """Discretise the task's actuator and build its level automaton as a switched task:
    levels as constant modes on one node, the automaton's edge costs as the mode graph's."""
    act = spec.actuators[task.actuator]
    circuit = spec.circuits[task.circuit]
    plant = plant_for(act, task.sample)
    levels, edges = level_automaton(circuit, act.electrical, task.sample, task.energy)
    final = tuple(FinalRow(plant.signal_index(f.signal), f.target, f.tolerance, f.span, f.weight)
                  for f in task.final)
    actuator = Load(act.name, plant, 0, initial_state(plant, task.start), final,
                    act.electrical.capacitance, act.electrical.leakage)
    modes = tuple(level_mode(lv.name, levels[lv.name]["voltage"], levels[lv.name]["hold_J"])
                  for lv in circuit.levels)
    return SwitchedTask(
        name=task.name, node_names=(ACTUATOR_NODE,),
        capacitances=np.array([actuator.capacitance or 0.0]),  # no capacitance: no charging energy
        supply=circuit.supply, modes=modes, graph=edges, initial_mode=circuit.initial,
        c0=np.array([levels[circuit.initial]["voltage"]], float), loads=(actuator,),
        steps=task.steps, Ts=plant.Ts, objective=task.objective.kind,
        energy_convention=task.energy, charge_limit=task.charge_limit, circuit=circuit.name,
        spans=dict(task.spans))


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


def is_level_task(t: SwitchedTask) -> bool:
    """Was ``t`` built from a level circuit (:func:`level_task`: every mode a constant
    ``level`` mode)? The predicate where a level circuit really differs from a mode
    circuit, and not the same as ``is_finite_state``: a mode circuit with only charge
    and drain modes has A_m = 0 too, but it still keeps its energy in the state part W
    (eq 3.19's products; a level task has all of it in the edge constants and W = 0)
    and its mode graph has no level voltages, so it takes the circuit chain and is
    certified by the circuit DP (:func:`pzc.certify.wanted`), where a level task gets
    the level passes, the level search and its own report."""
    return t.is_finite_state and all(m.kind == "level" for m in t.modes)

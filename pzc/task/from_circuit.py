"""Semantic task on a mode circuit -> :class:`pzc.task.switched.SwitchedTask`.

Discretises every actuator of the task, gives each circuit node its capacitance (the
attached actuator's, else the node's own), and turns each mode into its affine map:
assignments through :func:`pzc.semantic.affine.evaluate` with ``mu`` of the recovery
loop between the first two nodes, exchanges through
:class:`pzc.physics.recovery.RecoveryLoop` between their two nodes (eqs 3.6-3.9
generalised), unassigned nodes holding their value. An actuator's leakage makes its
node discharge while it floats and costs the supply Vs²/R·Ts per sample while it is
connected (:func:`leakage_effects`, docs/energy.md "Case 2").
"""
from __future__ import annotations

import numpy as np

from pzc.semantic import affine
from pzc.semantic import model
from pzc.task.discretize import plant_for
from pzc.task.from_levels import initial_state
from pzc.task.switched import Load, Mode, SwitchedTask
from pzc.task.plant import FinalRow
from pzc.physics.recovery import RecoveryLoop


class ModeBuildError(ValueError):
    """A value only known per task is wrong (a missing capacitance, an overdamped loop);
    ``span`` says where, ``expected`` what would be right."""

    def __init__(self, message: str, span, expected: str = ""):
        super().__init__(message)
        self.span, self.expected = span, expected


def node_capacitances(spec: model.Spec, task: model.Task, circuit: model.ModeCircuit) -> np.ndarray:
    attached = {circuit.node_index(d.node) if d.node else 0: spec.actuators[d.actuator]
                for d in drives_of(task)}
    caps = []
    for i, node in enumerate(circuit.nodes):
        act = attached.get(i)
        c_act = act.electrical.capacitance if act is not None else None
        if c_act is not None and node.capacitance is not None and \
                abs(c_act - node.capacitance) > 1e-9 * c_act:
            raise ModeBuildError(f"node '{node.name}' is declared with {node.capacitance:g} F but "
                                 f"actuator '{act.name}' on it has {c_act:g} F", node.span,
                                 expected=f"no capacitance on the node (it takes the actuator's) "
                                 f"or {c_act:g} F")
        cap = c_act if c_act is not None else node.capacitance
        if cap is None:
            raise ModeBuildError(f"node '{node.name}' has no capacitance: give it one "
                                 f"(`node {node.name} 1 nF`) or attach an actuator with a capacitance",
                                 node.span, expected=f"`node {node.name} CAPACITANCE` or "
                                 f"`actuator NAME at {node.name}` in the task")
        caps.append(cap)
    return np.array(caps)


def node_leakages(spec: model.Spec, task: model.Task, circuit: model.ModeCircuit) -> np.ndarray:
    """(n_c,) leakage resistance per node (the attached actuator's), inf where none."""
    out = np.full(len(circuit.nodes), np.inf)
    for d in drives_of(task):
        leak = spec.actuators[d.actuator].electrical.leakage
        if leak:
            out[circuit.node_index(d.node) if d.node else 0] = leak
    return out


def drives_of(task: model.Task) -> tuple:
    return task.drives or (model.Drive(task.actuator, None, task.span),)


def loop_between(circuit: model.ModeCircuit, c_from: float, c_to: float, span) -> RecoveryLoop:
    comps = circuit.components
    loop = RecoveryLoop(comps.inductance, comps.resistance, c_from, c_to, comps.diode)
    try:
        loop.mu
    except ValueError as exc:
        raise ModeBuildError(str(exc), span, expected="an underdamped loop: R² < 4L/Ceq") from None
    return loop


def compile_mode(circuit: model.ModeCircuit, mode: model.ModeDef, caps: np.ndarray,
                 leaks: np.ndarray | None = None, Ts: float = 0.0) -> Mode:
    """The mode's map c(k) = A c(k-1) + b with the leakage of the sample folded in."""
    A, b, G, h, supplied = ideal_map(circuit, mode, caps)
    if leaks is None or not np.isfinite(leaks).any():
        return Mode(mode.name, mode.kind, A, b, G, h, supplied, mode.span)
    decay, hold_J = leakage_effects(circuit, mode, A, b, caps, leaks, Ts, supplied)
    return Mode(mode.name, mode.kind, decay[:, None] * A, decay * b, G, h, supplied, mode.span,
                hold_J, decay)


def leakage_effects(circuit: model.ModeCircuit, mode: model.ModeDef, A, b, caps, leaks, Ts,
                    supplied) -> tuple[np.ndarray, float]:
    """(decay per node over the sample, supply energy of the hold) of one mode.

    A node whose row is a constant is held by a source for the whole sample: the
    supply (it pays Vs²/R·Ts, thesis eq 3.13 / eq 2.6) or ground (0 V, nothing flows).
    Any other node floats after the switching action and discharges through its
    leakage R: v(Ts) = exp(-Ts/(R·C)) v(0+). A leaky node held at another constant
    would need a source whose energy pzc does not count, so it is refused."""
    n = len(caps)
    decay, hold_J = np.ones(n), 0.0
    for i in np.flatnonzero(np.isfinite(leaks)):
        held = not A[i].any()
        if not held:
            decay[i] = np.exp(-Ts / (leaks[i] * caps[i]))
        elif i in supplied:
            hold_J += b[i] ** 2 / leaks[i] * Ts
        elif b[i] != 0.0:
            node = circuit.nodes[i].name
            raise ModeBuildError(
                f"mode '{mode.name}' holds node '{node}' at {b[i]:g} V from a source that is "
                f"neither the supply nor ground, so the hold loss through the actuator's "
                f"leakage has no source pzc could charge it to", mode.span,
                expected=f"`{node} = supply` or `{node} = 0 V` in a mode that holds a leaky node, "
                "or no `leakage` on the actuator")
    return decay, hold_J


def ideal_map(circuit: model.ModeCircuit, mode: model.ModeDef, caps: np.ndarray) -> tuple:
    """(A, b, G, h, supplied) of the mode without leakage (eqs 3.16-3.17 generalised)."""
    names = tuple(n.name for n in circuit.nodes)
    n = len(names)
    A, b = np.eye(n), np.zeros(n)
    G, h = np.zeros((0, n)), np.zeros(0)
    mu = None
    if circuit.components.has_loop and n >= 2:
        mu = loop_between(circuit, caps[0], caps[1], circuit.components.span).mu
    env = {"supply": circuit.supply, "diode": circuit.components.diode, "mu": mu}
    supplied = []
    for s in mode.statements:
        if isinstance(s, model.ModeAssign):
            row = affine.evaluate(s.expr, names, env)
            i = names.index(s.target)
            A[i], b[i] = row.coeffs, row.const
            if affine.is_supply(s.expr):
                supplied.append(i)
            continue
        i, j = names.index(s.source), names.index(s.target)
        Ax, bx = loop_between(circuit, caps[i], caps[j], s.span).affine()
        A[[i, j]] = 0.0
        A[np.ix_([i, j], [i, j])] = Ax
        b[[i, j]] = bx
        if circuit.components.diode > 0:  # the diode conducts from source to target only
            row = np.zeros(n)
            row[i], row[j] = -1.0, 1.0
            G, h = np.vstack([G, row]), np.append(h, -circuit.components.diode)
    return A, b, G, h, tuple(supplied)


def mode_graph(circuit: model.ModeCircuit) -> dict:
    """graph[a][b] = {} for every mode b that may follow mode a (all modes when the
    circuit lists no successors); the edge attributes are the task's defaults."""
    names = [m.name for m in circuit.modes]
    return {a: {b: {} for b in (names if circuit.successors is None else circuit.successors[a])}
            for a in names}


def mode_task(spec: model.Spec, task: model.Task) -> SwitchedTask:
    circuit: model.ModeCircuit = spec.circuits[task.circuit]
    if task.objective.kind == "error":  # the mode DP and mode IR have no quadratic objective
        raise ModeBuildError(
            f"`minimize error` is not supported on circuit '{circuit.name}' with nodes and "
            "modes (thesis Case 2) yet", task.spans.get("objective", task.span),
            expected="`minimize energy`, `minimize switches` or `maximize final NODE`, or a "
            "circuit with fixed levels for `minimize error`")
    caps = node_capacitances(spec, task, circuit)
    leaks = node_leakages(spec, task, circuit)
    modes = tuple(compile_mode(circuit, m, caps, leaks, task.sample) for m in circuit.modes)
    c0 = np.zeros(len(circuit.nodes))
    for sv in task.start:
        if sv.owner == "circuit":
            c0[circuit.node_index(sv.signal)] = sv.value
    loads = []
    for d in drives_of(task):
        act = spec.actuators[d.actuator]
        plant = plant_for(act, task.sample)
        own = "" if d.actuator == task.actuator else d.actuator
        starts = tuple(sv for sv in task.start if sv.owner in (own, d.actuator))
        finals = tuple(FinalRow(plant.signal_index(f.signal), f.target, f.tolerance, f.span)
                       for f in task.final if f.owner in (own, d.actuator))
        node = circuit.node_index(d.node) if d.node else 0
        loads.append(Load(act.name, plant, node, initial_state(plant, starts), finals,
                          float(caps[node]), act.electrical.leakage))
    obj = task.objective
    return SwitchedTask(
        name=task.name, node_names=tuple(n.name for n in circuit.nodes), capacitances=caps,
        supply=circuit.supply, modes=modes, graph=mode_graph(circuit),
        initial_mode=circuit.initial, c0=c0, loads=tuple(loads), steps=task.steps, Ts=task.sample,
        objective=obj.kind, sense=obj.sense,
        objective_node=circuit.node_index(obj.node) if obj.node else None,
        energy_convention=task.energy, charge_limit=task.charge_limit, circuit=circuit.name,
        spans=dict(task.spans))

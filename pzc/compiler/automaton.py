"""Circuit -> switch automaton as a networkx DiGraph, with the energy of every edge.

Energy conventions (documented in docs/energy.md):

* A ``charge`` edge connects the actuator (capacitance C) to the constant-voltage
  supply Vs. The supply delivers the charge C·(V_to - V_from) at voltage Vs, so it
  spends ``C·Vs·(V_to - V_from)`` joules; for the on-off circuit (0 -> U = Vs) that is
  C·U², the cost-to-switch of thesis eq 2.5 (half is stored, half is lost in the
  switch resistance whatever its value).
* A ``drain`` edge dumps the stored charge to ground and draws nothing from the supply.
* Holding level V for one sample costs V²/R·Ts through the leakage R (eq 2.6,
  cost-to-hold); no leakage given means no holding loss.

Thesis eq 2.5 writes the switching cost as C·U²·(u(k) - u(k-1))², which for binary u
charges C·U² on every *change*, rises and falls alike. Starting from 0 V a sequence
has as many falls as rises, or one fewer, so eq 2.5 is about twice the energy the
supply really delivers; pzc counts the externally powered chargings (0 -> on).
"""
from __future__ import annotations

import networkx as nx

from pzc.compiler import model


def charge_energy(capacitance: float, supply: float, v_from: float, v_to: float) -> float:
    """Energy drawn from a constant-voltage supply to charge C from v_from to v_to."""
    return capacitance * supply * max(v_to - v_from, 0.0)


def hold_energy(voltage: float, leakage: float | None, Ts: float) -> float:
    """Eq 2.6 per sample: V²/R·Ts."""
    return 0.0 if not leakage else voltage**2 / leakage * Ts


def build_automaton(circuit: model.Circuit, electrical: model.Electrical, Ts: float) -> nx.DiGraph:
    """Levels as nodes, switch actions as edges, holds as self-loops, costs attached."""
    C = electrical.capacitance or 0.0
    g = nx.DiGraph(name=circuit.name, initial=circuit.initial, supply=circuit.supply)
    for lv in circuit.levels:
        g.add_node(lv.name, voltage=lv.voltage, hold_J=hold_energy(lv.voltage, electrical.leakage, Ts))
        g.add_edge(lv.name, lv.name, kind="hold", energy_J=0.0, charges=0, switch=0)
    for e in circuit.edges:
        v_from, v_to = circuit.level(e.source).voltage, circuit.level(e.target).voltage
        energy = charge_energy(C, circuit.supply, v_from, v_to) if e.kind == "charge" else 0.0
        g.add_edge(e.source, e.target, kind=e.kind, energy_J=energy,
                   charges=int(e.kind == "charge"), switch=1)
    return g


EDGE_COLOURS = {"charge": "red", "drain": "gray40", "hold": "black"}


def to_dot(g: nx.DiGraph) -> str:
    """The automaton in Graphviz DOT, edges coloured by kind (for `pzc graph`)."""
    lines = [f'digraph "{g.graph.get("name", "circuit")}" {{', "  rankdir=LR;"]
    initial = g.graph.get("initial")
    for node, d in g.nodes(data=True):
        shape = "doublecircle" if node == initial else "circle"
        lines.append(f'  "{node}" [shape={shape}, label="{node}\\n{d["voltage"]:g} V"];')
    for a, b, d in g.edges(data=True):
        label = d["kind"]
        if d["energy_J"] > 0:
            label += f'\\n{d["energy_J"] * 1e9:.4g} nJ'
        colour = EDGE_COLOURS.get(d["kind"], "blue")
        lines.append(f'  "{a}" -> "{b}" [label="{label}", color="{colour}", fontcolor="{colour}"];')
    lines.append("}")
    return "\n".join(lines)

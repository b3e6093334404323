"""Circuit -> switch automaton, with the energy of every edge: as plain adjacency
(:func:`level_automaton`, what a compile uses) or as a networkx DiGraph
(:func:`build_automaton`, for drawing and inspection).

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

from typing import TYPE_CHECKING

from pzc.semantic import model
from pzc.util.engineering import format_si
from pzc.physics.recovery import RecoveryLoop

if TYPE_CHECKING:  # networkx is imported only to build the drawable graph
    import networkx as nx


def charge_energy(capacitance: float, supply: float, v_from: float, v_to: float,
                  convention: str = "drawn") -> float:
    """Supply energy of charging C from v_from to v_to: ``drawn`` is what a constant-
    voltage supply delivers, C·Vs·Δu; ``quadratic`` is thesis eq 3.12, C·(u_to² - u_from²)."""
    if convention == "quadratic":
        return capacitance * max(v_to**2 - v_from**2, 0.0)
    return capacitance * supply * max(v_to - v_from, 0.0)


def level_voltages(circuit: model.Circuit, capacitance: float) -> dict:
    """{level: (actuator V, storage V)}: given levels hold an empty storage; computed ones
    (``after transfer from X`` / ``after return from X``) follow the recovery loop
    between the actuator and the storage (eqs 3.6-3.9, unequal capacitances allowed)."""
    out = {lv.name: (lv.voltage, 0.0) for lv in circuit.levels if lv.computed is None}
    pending = [lv for lv in circuit.levels if lv.computed is not None]
    comps = circuit.components
    while pending:
        progressed = False
        for lv in list(pending):
            action, source = lv.computed
            if source not in out:
                continue
            u, s = out[source]
            if action == "transfer":  # actuator -> storage
                loop = RecoveryLoop(comps.inductance, comps.resistance, capacitance, comps.storage, comps.diode)
                out[lv.name] = loop.exchange(u, s)
            else:  # storage -> actuator
                loop = RecoveryLoop(comps.inductance, comps.resistance, comps.storage, capacitance, comps.diode)
                s1, u1 = loop.exchange(s, u)
                out[lv.name] = (u1, s1)
            pending.remove(lv)
            progressed = True
        if not progressed:
            raise ValueError("computed levels refer to each other in a cycle: "
                             + ", ".join(lv.name for lv in pending))
    return out


def hold_energy(voltage: float, leakage: float | None, Ts: float) -> float:
    """Eq 2.6 per sample: V²/R·Ts."""
    return 0.0 if not leakage else voltage**2 / leakage * Ts


def level_automaton(circuit: model.Circuit, electrical: model.Electrical, Ts: float,
                    convention: str = "drawn") -> tuple[dict, dict]:
    """(levels, edges): per level its attributes ``voltage``, ``storage_V`` and ``hold_J``;
    ``edges[a][b]`` the attributes of the switch action a -> b (``kind``, ``energy_J``,
    ``charges``, ``switch``), holds as self-loops, every level a key of ``edges``.

    Transfer and return edges (thesis Fig 3.3) move charge through the recovery loop
    and draw nothing from the supply; the storage voltage each level implies is kept
    as ``storage_V``."""
    C = electrical.capacitance or 0.0
    volts = level_voltages(circuit, C)
    levels, edges = {}, {}
    for lv in circuit.levels:
        v, s = volts[lv.name]
        levels[lv.name] = {"voltage": v, "storage_V": s, "hold_J": hold_energy(v, electrical.leakage, Ts)}
        edges[lv.name] = {lv.name: {"kind": "hold", "energy_J": 0.0, "charges": 0, "switch": 0}}
    for e in circuit.edges:
        v_from, v_to = volts[e.source][0], volts[e.target][0]
        energy = charge_energy(C, circuit.supply, v_from, v_to, convention) if e.kind == "charge" else 0.0
        edges[e.source][e.target] = {"kind": e.kind, "energy_J": energy,
                                     "charges": int(e.kind == "charge"), "switch": 1}
    return levels, edges


def build_automaton(circuit: model.Circuit, electrical: model.Electrical, Ts: float,
                    convention: str = "drawn") -> nx.DiGraph:
    """:func:`level_automaton` as a networkx DiGraph: levels as nodes with their
    attributes, switch actions as edges, holds as self-loops, costs attached."""
    import networkx as nx

    levels, edges = level_automaton(circuit, electrical, Ts, convention)
    g = nx.DiGraph(name=circuit.name, initial=circuit.initial, supply=circuit.supply,
                   energy_convention=convention)
    g.add_nodes_from(levels.items())
    g.add_edges_from((a, b, d) for a, succ in edges.items() for b, d in succ.items())
    return g


#: edge colours of thesis Figs 3.3-3.5: red draws on the supply, green recovers charge,
#: black holds, blue discharges
EDGE_COLOURS = {"charge": "red", "transfer": "darkgreen", "return": "darkgreen",
                "recover": "darkgreen", "hold": "black", "drain": "blue"}


#: what each colour means, for the legend of `pzc graph`
COLOUR_MEANINGS = (("red", "charge: draws on the supply"), ("darkgreen", "transfer / recover charge"),
                   ("black", "hold"), ("blue", "drain: discharge"))


def dot_legend() -> list[str]:
    """DOT lines of a legend node: one coloured line per edge colour (Figs 3.3-3.5)."""
    rows = "".join(f'<TR><TD><FONT COLOR="{c}">&#8594;</FONT></TD><TD ALIGN="LEFT">'
                   f'<FONT COLOR="{c}">{text}</FONT></TD></TR>' for c, text in COLOUR_MEANINGS)
    return ['  "legend" [shape=plaintext, label=<<TABLE BORDER="1" CELLBORDER="0" CELLSPACING="2">'
            f'<TR><TD COLSPAN="2"><B>edge colours</B></TD></TR>{rows}</TABLE>>];']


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
            label += "\\n" + format_si(d["energy_J"], "J")
        colour = EDGE_COLOURS.get(d["kind"], "blue")
        lines.append(f'  "{a}" -> "{b}" [label="{label}", color="{colour}", fontcolor="{colour}"];')
    lines += dot_legend() + ["}"]
    return "\n".join(lines)

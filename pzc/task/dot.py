"""A mode automaton in Graphviz DOT (``pzc graph``), drawn like thesis Figs 3.4-3.5.

Nodes are the modes, labelled with their maps (``u := 20, us := 0``); an edge a -> b is
coloured by what taking mode b does: red draws on the supply, green recovers charge,
black holds, blue discharges (the colours of Fig 3.4). A self-loop repeats its mode
(another exchange for a recover mode), so it has its mode's colour.
"""
from __future__ import annotations

import numpy as np

from pzc.task.automaton import EDGE_COLOURS
from pzc.task.switched import SwitchedTask


def map_text(task: SwitchedTask, m: int) -> str:
    """``u := 0.07 u + 0.93 us`` per changed node; unchanged nodes are left out."""
    mode, names, parts = task.modes[m], task.node_names, []
    for i, name in enumerate(names):
        row, const = mode.A[i], mode.b[i]
        if np.allclose(row, np.eye(len(names))[i]) and const == 0.0:
            continue
        terms = [(c, names[j]) for j, c in enumerate(row) if abs(c) > 1e-12]
        if const != 0.0 or not terms:
            terms.append((const, ""))
        parts.append(f"{name} := " + _signed_sum(terms))
    return "\\n".join(parts) or "hold"


def _signed_sum(terms) -> str:
    """``0.07 u - 0.31 us + 2`` from (coefficient, name) pairs; name "" is a constant."""
    out = []
    for i, (c, name) in enumerate(terms):
        mag = abs(c)
        text = name if name and mag == 1.0 else (f"{mag:.4g} {name}".strip())
        sign = ("-" if c < 0 else "") if i == 0 else (" - " if c < 0 else " + ")
        out.append(sign + text)
    return "".join(out)


#: rank (row of the layered layout, top first) of each mode kind
KIND_RANK = {"charge": 0, "transfer": 1, "return": 1, "recover": 1, "hold": 2, "drain": 3}


def grouped_edges(task: SwitchedTask) -> tuple[list, list]:
    """(hubs, edges) of the mode graph with parallel edges grouped: the modes b that
    share one set P of predecessors (|P| > 1, at least two such b) are reached through
    one hub node, P -> hub -> b, instead of |P| x |b| edges; a hub whose P is every mode
    stands for "from any mode" and has no incoming edges. hubs: (name, predecessors,
    label); edges: (source, target) in the order of the graph."""
    modes = [m.name for m in task.modes]
    preds = {b: tuple(a for a in modes if b in task.graph.get(a, ())) for b in modes}
    by_set: dict[tuple, list] = {}
    for b, p in preds.items():
        by_set.setdefault(p, []).append(b)
    hubs, edges, via = [], [], {}
    for p, targets in by_set.items():
        if len(p) > 1 and len(targets) > 1:
            name = f"hub{len(hubs) + 1}"
            label = "from any mode" if len(p) == len(modes) else "from " + ", ".join(p)
            hubs.append((name, () if len(p) == len(modes) else p, label))
            via.update({b: name for b in targets})
    for hub, p, _ in hubs:
        edges += [(a, hub) for a in p]
    edges += [(via[b], b) for b in modes if b in via]
    edges += [(a, b) for a in modes for b in task.graph.get(a, ()) if b not in via]
    return hubs, edges


def to_dot_modes(task: SwitchedTask) -> str:
    """The mode automaton, laid out in rows by kind (charge, transfer/recover, hold,
    drain), parallel edges grouped through hubs (:func:`grouped_edges`), with a legend."""
    from pzc.task.automaton import dot_legend

    lines = [f'digraph "{task.circuit or task.name}" {{', "  rankdir=TB; nodesep=0.4; ranksep=0.6;"]
    for m, mode in enumerate(task.modes):
        shape = "doublecircle" if mode.name == task.initial_mode else "box"
        lines.append(f'  "{mode.name}" [shape={shape}, label="{mode.name} ({mode.kind})\\n'
                     f'{map_text(task, m)}"];')
    rows: dict[int, list] = {}
    for mode in task.modes:
        rows.setdefault(KIND_RANK.get(mode.kind, 2), []).append(mode.name)
    for names in (rows[r] for r in sorted(rows)):
        lines.append("  { rank=same; " + " ".join(f'"{n}";' for n in names) + " }")
    hubs, edges = grouped_edges(task)
    for name, _, label in hubs:
        lines.append(f'  "{name}" [shape=ellipse, style=dashed, fontsize=10, label="{label}"];')
    kinds = {mode.name: mode.kind for mode in task.modes}
    for a, b in edges:  # an edge is coloured by what taking its target does (Fig 3.4)
        colour = EDGE_COLOURS.get(kinds[b], "gray40") if b in kinds else "gray40"
        lines.append(f'  "{a}" -> "{b}" [color="{colour}"' + (", arrowhead=none" if b not in kinds else "") + "];")
    lines += dot_legend() + ["}"]
    return "\n".join(lines)

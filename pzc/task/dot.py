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


def to_dot_modes(task: SwitchedTask) -> str:
    lines = [f'digraph "{task.circuit or task.name}" {{', "  rankdir=LR;"]
    for m, mode in enumerate(task.modes):
        shape = "doublecircle" if mode.name == task.initial_mode else "box"
        lines.append(f'  "{mode.name}" [shape={shape}, label="{mode.name} ({mode.kind})\\n'
                     f'{map_text(task, m)}"];')
    kinds = {mode.name: mode.kind for mode in task.modes}
    for a, b in ((a, b) for a in task.graph for b in task.graph[a]):  # a hold (and staying in a hold mode) is black
        colour = EDGE_COLOURS.get(kinds[b], "gray40")
        lines.append(f'  "{a}" -> "{b}" [color="{colour}"];')
    lines.append("}")
    return "\n".join(lines)

"""Semantic checks of charge-recovery circuits (thesis chapter III).

A circuit block is either *level-based* (Case 1, Fig 3.3: ``level`` and ``A -> B
kind`` lines; levels in volts or ``level i1 after transfer from on``) or *mode-based*
(Case 2, eqs 3.16-3.18: ``node`` and ``mode`` lines, optional ``next`` lines). This
mixin of :class:`pzc.semantic.analyser.Analyser` checks the recovery components and
the mode-based form; the level-based checks stay in ``semantic.py``.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Optional

from pzc.semantic import affine
from pzc.semantic import model
from pzc.physics.recovery import NotUnderdamped, RecoveryLoop
from pzc.diagnostics import PzcError, suggest
from pzc.grammar import ast
from pzc.codes import Code

COMPONENT_KEYS = ("storage", "inductance", "resistance", "diode")
GENERIC_MU = math.e / 5  # 0.5437: no simple expression of it is zero
_MODE_FIELDS = ("node", "mode", "next")
_LEVEL_FIELDS = ("level", "edge")


class CircuitChecks:
    """Methods used by Analyser.circuit (they report into ``self.sink``)."""

    def circuit_form(self, block: ast.Block) -> Optional[str]:
        """"levels" or "modes"; reports a block that mixes both."""
        has_modes = [f for f in block.fields if f.key in _MODE_FIELDS]
        has_levels = [f for f in block.fields if f.key in _LEVEL_FIELDS]
        if has_modes and has_levels:
            self.error(Code.CIRCUIT_FORM, f"circuit '{block.name.text}' mixes levels and modes",
                       has_modes[0].key_span,
                       expected="either `level`/edge lines (fixed levels, thesis Case 1) or "
                       "`node`/`mode` lines (circuit state, Case 2)",
                       help="split it into two circuits")
            return None
        return "modes" if has_modes else "levels"

    def components(self, fields) -> model.Components:
        values = {}
        units = {"storage": "F", "inductance": "H", "resistance": "ohm", "diode": "V"}
        for key in COMPONENT_KEYS:
            if key in fields:
                strict = key in ("storage", "inductance")
                values[key] = self.positive(fields[key].value, units[key], f"the {key}", strict=strict)
        span = next((fields[k].span for k in COMPONENT_KEYS if k in fields), None)
        return model.Components(
            storage=values.get("storage"), inductance=values.get("inductance"),
            resistance=values.get("resistance") or 0.0, diode=values.get("diode") or 0.0,
            **({"span": span} if span is not None else {}),
            **({"resistance_span": fields["resistance"].span} if "resistance" in fields else {}))

    # -- Case 1: computed levels ----------------------------------------------------------
    def computed_level(self, block, decl: ast.ComputedLevel, declared, comps) -> bool:
        ok = True
        if decl.action.text not in model.LEVEL_ACTIONS:
            self.error(Code.UNKNOWN_NAME, f"unknown recovery action '{decl.action.text}'", decl.action.span,
                       expected="transfer or return", help=suggest(decl.action.text, model.LEVEL_ACTIONS))
            ok = False
        if decl.source.text not in declared:
            self.error(Code.UNKNOWN_NAME, f"unknown level '{decl.source.text}'", decl.source.span,
                       expected="a level declared above", help=suggest(decl.source.text, declared))
            ok = False
        elif decl.action.text == "return":
            src = declared[decl.source.text]
            if not (isinstance(src, ast.ComputedLevel) and src.action.text == "transfer"):
                self.error(Code.LEVEL, f"'{decl.source.text}' leaves nothing in the storage to return",
                           decl.source.span, expected="a level reached by a transfer "
                           "(`level X after transfer from ...`)",
                           help="the storage holds charge only after a transfer (thesis Fig 3.3)")
                ok = False
        missing = [k for k in ("inductance", "storage") if getattr(comps, k) is None]
        if missing:
            self.error(Code.MISSING_FIELD, f"level '{decl.name.text}' is computed from the recovery "
                       f"loop, but circuit '{block.name.text}' has no {' or '.join(missing)}",
                       decl.span, expected="`storage`, `inductance` (and `resistance`) lines",
                       help="add e.g. `storage 1 nF` and `inductance 1 mH`, or give the level in volts")
            ok = False
        return ok

    def computed_levels_acyclic(self, levels: dict) -> bool:
        """Reports computed levels that refer to each other in a cycle (each needs its
        source's voltage first, eqs 3.6-3.9), at the first level line of the cycle."""
        sources = [(lv.name, lv.computed[1]) for lv in levels.values()
                   if lv.computed is not None and lv.computed[1] in levels]
        if not sources:  # no computed level refers to another: no cycle, no networkx import
            return True
        import networkx as nx

        graph = nx.DiGraph(sources)
        ok = True
        for cycle in nx.simple_cycles(graph):
            members = sorted(cycle, key=lambda name: levels[name].span.line)
            first, rest = levels[members[0]], [levels[name] for name in members[1:]]
            others = "; ".join(f"line {lv.span.line}: `{self.text(lv.span)}`" for lv in rest)
            self.error(Code.LEVEL_CYCLE, "computed levels refer to each other in a cycle: "
                       + ", ".join(members), first.span,
                       expected="each computed level computed from a level given in volts, "
                       "directly or through other computed levels",
                       help=(f"the cycle closes at {others}; " if others else "")
                       + "give one of these levels in volts")
            ok = False
        return ok

    def recovery_loop_rings(self, circ: model.Circuit, act: model.Actuator) -> bool:
        """Computed levels need an underdamped loop between the actuator and the storage
        (eq 3.6: β² = 1/(L·Ceq) - α² > 0); reported at the `resistance` line that damps it.
        Ceq is the same for a transfer and a return, so one loop is checked."""
        comps, capacitance = circ.components, act.electrical.capacitance
        computed = [lv for lv in circ.levels if lv.computed]
        if not computed or comps.inductance is None or comps.storage is None:
            return True
        if capacitance is None:
            self.error(Code.MISSING_FIELD, f"level '{computed[0].name}' is computed from the recovery "
                       f"loop, which needs the capacitance of actuator '{act.name}'", computed[0].span,
                       expected="an actuator with a capacitance",
                       help=f"give actuator '{act.name}' a capacitance (e.g. `capacitance 1 nF`) "
                       "or this level in volts")
            return False
        try:
            RecoveryLoop(comps.inductance, comps.resistance, capacitance, comps.storage).beta
        except NotUnderdamped as exc:
            span = comps.resistance_span if comps.resistance_span.line else comps.span
            self.error(Code.OVERDAMPED, str(exc), span, expected="an underdamped loop: R² < 4L/Ceq, "
                       f"with Ceq the series capacitance of actuator '{act.name}' and the storage",
                       help="lower the resistance, or raise the inductance")
            return False
        return True

    # -- Case 2: what the task's actuators decide (pzc.task.from_circuit builds from it) --------
    def mode_circuit_fits(self, drives, circ: model.ModeCircuit) -> bool:
        """A circuit with nodes, given the task's actuators: every node has a capacitance,
        every recovery loop rings (eq 3.6), a leaky node is held only by the supply or
        ground (docs/energy.md "Case 2"). Checked here so that `pzc check` reports it."""
        caps = self.node_capacitances(drives, circ)
        if caps is None or not self.mode_loops_ring(circ, caps):
            return False
        return self.leaky_holds_sourced(drives, circ, caps)

    @staticmethod
    def drive_nodes(drives, circ: model.ModeCircuit) -> dict:
        """{node index: actuator}; a first actuator without ``at`` is on the first node."""
        return {circ.node_index(ref.node.text) if ref.node is not None else 0: act
                for act, ref in drives}

    def node_capacitances(self, drives, circ: model.ModeCircuit) -> Optional[list]:
        """Each node's capacitance: the attached actuator's, else the node's own."""
        attached, caps, ok = self.drive_nodes(drives, circ), [], True
        for i, node in enumerate(circ.nodes):
            act = attached.get(i)
            c_act = act.electrical.capacitance if act is not None else None
            if c_act is not None and node.capacitance is not None and \
                    abs(c_act - node.capacitance) > 1e-9 * c_act:
                self.error(Code.NODE_CAPACITANCE, f"node '{node.name}' is declared with "
                           f"{node.capacitance:g} F but actuator '{act.name}' on it has {c_act:g} F",
                           node.span, expected=f"no capacitance on the node (it takes the actuator's) "
                           f"or {c_act:g} F")
                ok = False
            cap = c_act if c_act is not None else node.capacitance
            if cap is None:
                self.error(Code.NODE_CAPACITANCE, f"node '{node.name}' has no capacitance: give it one "
                           f"(`node {node.name} 1 nF`) or attach an actuator with a capacitance",
                           node.span, expected=f"`node {node.name} CAPACITANCE` or "
                           f"`actuator NAME at {node.name}` in the task")
                ok = False
            caps.append(cap)
        return caps if ok else None

    def mode_loops_ring(self, circ: model.ModeCircuit, caps: list) -> bool:
        """The loop between the first two nodes (it defines ``mu``) and the loop of each
        exchange must be underdamped; each pair of nodes is reported once."""
        comps, names = circ.components, [n.name for n in circ.nodes]
        if not comps.has_loop:
            return True
        pairs = {}  # (i, j) -> span of the first line that needs this loop
        if len(names) >= 2:
            pairs[(0, 1)] = comps.resistance_span if comps.resistance_span.line else comps.span
        for mode in circ.modes:
            for s in mode.statements:
                if isinstance(s, model.ModeExchange):
                    i, j = sorted((names.index(s.source), names.index(s.target)))
                    pairs.setdefault((i, j), s.span)
        ok = True
        for (i, j), span in pairs.items():
            try:
                RecoveryLoop(comps.inductance, comps.resistance, caps[i], caps[j]).beta
            except NotUnderdamped as exc:
                self.error(Code.OVERDAMPED, str(exc), span, expected="an underdamped loop: R² < 4L/Ceq, "
                           f"with Ceq the series capacitance of nodes '{names[i]}' and '{names[j]}'",
                           help="lower the resistance, or raise the inductance")
                ok = False
        return ok

    def leaky_holds_sourced(self, drives, circ: model.ModeCircuit, caps: list) -> bool:
        """A mode that sets a leaky actuator's node to a constant holds it from a source for
        the whole sample; pzc charges that hold to the supply (Vs²/R·Ts, eq 3.13) or to
        nothing (ground), so any other constant is refused."""
        leaky = {i for i, act in self.drive_nodes(drives, circ).items() if act.electrical.leakage}
        if not leaky:
            return True
        names = tuple(n.name for n in circ.nodes)
        comps = circ.components
        mu = RecoveryLoop(comps.inductance, comps.resistance, caps[0], caps[1], comps.diode).mu \
            if comps.has_loop and len(names) >= 2 else None
        env = {"supply": circ.supply, "diode": comps.diode, "mu": mu}
        ok = True
        for mode in circ.modes:
            for s in mode.statements:
                if not isinstance(s, model.ModeAssign) or names.index(s.target) not in leaky \
                        or affine.is_supply(s.expr):
                    continue
                row = affine.evaluate(s.expr, names, env)
                if not row.coeffs.any() and row.const != 0.0:
                    self.error(Code.LEAKY_HOLD, f"mode '{mode.name}' holds node '{s.target}' at "
                               f"{row.const:g} V from a source that is neither the supply nor ground, "
                               "so the hold loss through the actuator's leakage has no source pzc "
                               "could charge it to", s.span, expected=f"`{s.target} = supply` or "
                               f"`{s.target} = 0 V` in a mode that holds a leaky node, or no "
                               "`leakage` on the actuator")
                    ok = False
        return ok

    # -- Case 2: nodes, modes, mode graph ---------------------------------------------------
    def mode_circuit(self, block: ast.Block, fields, supply, comps) -> Optional[model.ModeCircuit]:
        nodes = self.nodes(block)
        modes = self.modes(block, nodes, supply, comps)
        if nodes is None or modes is None:
            return None
        successors = self.mode_graph(block, modes)
        initial = self.initial_mode(fields.get("initial"), modes)
        if successors is False or initial is None or supply is None:
            return None
        return model.ModeCircuit(block.name.text, supply, comps, tuple(nodes.values()),
                                 tuple(modes.values()), successors, initial, block.span)

    def distinct(self, block, key: str, what: str):
        """(declarations of ``key`` with first-seen names, no duplicate): reports repeats."""
        seen, unique = set(), []
        for f in block.all(key):
            d = f.value
            if d.name.text in seen:
                self.error(Code.DUPLICATE, f"{what} '{d.name.text}' is declared twice", d.name.span,
                           expected=f"distinct {what} names")
                continue
            seen.add(d.name.text)
            unique.append(d)
        return unique, len(unique) == len(block.all(key))

    def nodes(self, block) -> Optional[dict]:
        decls, ok = self.distinct(block, "node", "node")
        out = {}
        for d in decls:
            cap = None if d.capacitance is None else self.positive(d.capacitance, "F", "a node capacitance")
            out[d.name.text] = model.Node(d.name.text, cap, d.span)
        if not out:
            self.error(Code.MISSING_FIELD, f"circuit '{block.name.text}' has modes but no nodes",
                       block.name.span, expected="`node u` (the actuator) and e.g. `node us 1 nF`")
            return None
        return out if ok else None

    def modes(self, block, nodes, supply, comps) -> Optional[dict]:
        decls, ok = self.distinct(block, "mode", "mode")
        out = {}
        for d in decls:
            mode = self.mode(d, nodes, supply, comps) if nodes is not None else None
            ok &= mode is not None
            if mode is not None:
                out[d.name.text] = mode
        if not block.all("mode"):
            self.error(Code.MISSING_FIELD, f"circuit '{block.name.text}' has nodes but no modes",
                       block.name.span, expected="`mode NAME KIND { node = ..., ... }` lines")
            return None
        return out if ok else None

    def mode(self, d: ast.ModeDecl, nodes, supply, comps) -> Optional[model.ModeDef]:
        ok = True
        if d.kind.text not in model.MODE_KINDS:
            self.error(Code.UNKNOWN_NAME, f"unknown mode kind '{d.kind.text}'", d.kind.span,
                       expected="one of: " + ", ".join(model.MODE_KINDS),
                       help=suggest(d.kind.text, model.MODE_KINDS))
            ok = False
        assigned, stmts = {}, []
        names = tuple(nodes)
        # a generic stand-in for mu: its real value needs the task's capacitances (checked
        # again when the task is built); structural errors do not depend on it
        env = {"supply": supply or 0.0, "diode": comps.diode,
               "mu": GENERIC_MU if comps.has_loop else None}
        for s in d.statements:
            targets = [s.target] if isinstance(s, ast.Assign) else [s.source, s.target]
            for t in targets:
                if t.text not in nodes:
                    self.error(Code.UNKNOWN_NAME, f"unknown node '{t.text}'", t.span,
                               expected="one of: " + ", ".join(nodes), help=suggest(t.text, nodes))
                    ok = False
                elif t.text in assigned:
                    self.error(Code.DUPLICATE, f"mode '{d.name.text}' sets node '{t.text}' twice", t.span,
                               expected="each node at most once per mode")
                    ok = False
                assigned.setdefault(t.text, s)
            if isinstance(s, ast.Assign):
                try:
                    affine.evaluate(s.expr, names, env)
                except PzcError as err:
                    self.sink.items.extend(replace(d, text=d.text or self.text(d.span))
                                           for d in err.diagnostics)
                    ok = False
                stmts.append(model.ModeAssign(s.target.text, s.expr, s.span))
            else:
                if s.source.text == s.target.text:
                    self.error(Code.SELF_EDGE, "an exchange needs two different nodes", s.span,
                               expected="`exchange u us`")
                    ok = False
                if not comps.has_loop:
                    self.error(Code.MISSING_FIELD, "an exchange needs the recovery loop", s.span,
                               expected="an `inductance` (and `resistance`) line in the circuit")
                    ok = False
                stmts.append(model.ModeExchange(s.source.text, s.target.text, s.span))
        supplied = [s for s in stmts if isinstance(s, model.ModeAssign) and affine.is_supply(s.expr)]
        if ok and d.kind.text in model.MODE_KINDS and d.kind.text != "charge" and supplied:
            self.error(Code.MODE_KIND, f"mode '{d.name.text}' connects node '{supplied[0].target}' to the "
                       f"supply but is declared '{d.kind.text}'", d.kind.span,
                       expected="kind `charge` for a mode that draws on the supply",
                       help="only charge modes count as chargings (`limit charges`) and are "
                       "costed and drawn as supply draws")
            ok = False
        if ok and d.kind.text == "charge" and not supplied:
            self.error(Code.MODE_KIND, f"charge mode '{d.name.text}' connects no node to the supply",
                       d.span, expected="an assignment `NODE = supply`",
                       help="or give the mode another kind (recover, hold, drain)")
            ok = False
        return model.ModeDef(d.name.text, d.kind.text, tuple(stmts), d.span) if ok else None

    def mode_graph(self, block, modes):
        """``next`` lines -> successor dict; None when there are none (complete graph).

        A ``next`` line restricts the successors of the mode it names; modes without one
        may be followed by any mode (thesis 3.1.2: any of w1..w7 may follow any)."""
        lines = block.all("next")
        if not lines:
            return None
        named = {f.value.source.text for f in lines}
        succ = {m: () if m in named else tuple(modes) for m in modes}
        ok = True
        for f in lines:
            d: ast.NextDecl = f.value
            for name in (d.source, *d.targets):
                if name.text not in modes:
                    self.error(Code.UNKNOWN_NAME, f"unknown mode '{name.text}'", name.span,
                               expected="one of: " + ", ".join(modes), help=suggest(name.text, modes))
                    ok = False
            if ok:
                succ[d.source.text] = tuple(dict.fromkeys(succ[d.source.text] + tuple(t.text for t in d.targets)))
        return succ if ok else False

    def initial_mode(self, field, modes) -> Optional[str]:
        """The mode before step 0: as given, else the first drain mode, else the first."""
        if field is None:
            drains = [m for m in modes.values() if m.kind == "drain"]
            return (drains[0] if drains else next(iter(modes.values()))).name
        name = field.value
        if name.text not in modes:
            self.error(Code.UNKNOWN_NAME, f"unknown mode '{name.text}'", name.span,
                       expected="one of: " + ", ".join(modes), help=suggest(name.text, modes))
            return None
        return name.text

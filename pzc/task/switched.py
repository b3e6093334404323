"""The switched task: the one problem type every circuit becomes (thesis Cases 1 and 2).

A circuit has nodes (capacitor voltages: the actuator u, the storage us, a
second actuator, ...) collected in the circuit state c. At every step exactly one mode
is active (eq 3.18) and maps the state affinely,

    c(k) = A_m c(k-1) + b_m            (eqs 3.16-3.17, one (A_m, b_m) per w_m),

provided the mode's guard G_m c(k-1) <= h_m holds (a diode only conducts one way).
Which mode may follow which is the mode graph, an adjacency mapping over mode names
(``graph[a][b]``: the attributes of the edge a -> b; a networkx DiGraph is one, and the
task builders give plain dicts, so a compile needs no networkx). Actuator ``load``
j is driven by node ``loads[j].node``: its plant sees u_j(k) = c_node(k) for the
whole sample k.

A circuit with fixed levels (thesis Case 1) is the special case whose modes have
A_m = 0: mode m is level m and puts the actuator node at b_m = the level's voltage
whatever came before (:mod:`pzc.task.from_levels`). :attr:`SwitchedTask.is_finite_state`
says so; it picks the cheaper lowering (no circuit state, no products w·c) and the
meet-in-the-middle search instead of the circuit DP, for the same problem type.

Edge costs are affine in the state: entering mode b from mode a at step k costs
``e_ab + W_b · terms(c(k-1)) + hold_b`` (the edge constant ``energy_J`` of the mode
graph, the state part of the chosen energy convention, the hold against leakage).
Fixed levels put everything in the edge constants (eq 2.5 with the drawn-energy
convention, docs/energy.md); mode circuits put it in W (eq 3.12). Each edge also says
whether it closes the supply switch (``charges``, the count eq 3.21 limits) and whether
it changes the mode (``switch``).

This is the input of the reformulation passes (``pzc.lower``), of the exact solvers
and of the independent check. Everything is in SI units; nothing here imports a solver.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from functools import cached_property
from typing import Mapping, Optional

import numpy as np

from pzc.task.plant import DiscretePlant, FinalRow
from pzc.diagnostics import NO_SPAN, Span

#: the mode graph: graph[a][b] is the attribute mapping of the edge a -> b (b may follow
#: a), every mode a key; ``networkx.DiGraph`` is such a mapping (G[a][b] is the edge data)
ModeGraph = Mapping[str, Mapping[str, Mapping]]

MODE_KINDS = ("charge", "recover", "hold", "drain", "level")
ENERGY_CONVENTIONS = ("drawn", "quadratic")


class Objective(str, Enum):
    """What a task minimises (or, for FINAL_NODE, maximises or minimises): supply energy
    (eqs 2.5-2.6, 3.12-3.13), mode changes, the weighted final tracking error (eq 2.9 with
    weights, eq 4.17) or the last value of a circuit node (eq 3.20). The values are the
    spec's words, so an Objective compares equal to them."""

    ENERGY = "energy"
    SWITCHES = "switches"
    ERROR = "error"
    FINAL_NODE = "final"

    def __str__(self) -> str:
        return self.value

    __format__ = str.__format__


MODE_OBJECTIVES = tuple(o.value for o in Objective)


@dataclass(frozen=True)
class Mode:
    """One switch configuration w_m: c(k) = A c(k-1) + b when G c(k-1) <= h.

    ``supplied`` lists the nodes connected to the supply in this mode (their row of A
    is zero and b is the supply voltage); they are what the energy models charge for.

    Leakage (an actuator's ``leakage`` R on its node; docs/energy.md, "Case 2"): c(k) is
    the circuit state at the *end* of sample k. A node the mode connects to the supply
    or to ground stays there for the sample; the supply pays its leakage current,
    ``hold_J`` = Σ Vs²/R·Ts over the supplied leaky nodes (thesis eq 3.13, the Case-1
    cost-to-hold of eq 2.6). Every other leaky node floats after the switching action
    and discharges through R: its row of A and b is scaled by ``decay`` = exp(-Ts/(R·C))
    (the thesis's 3.3.4 remark that leakage makes "voltage and charge decrease
    significantly over the entire course of a motion"). The maps A, b include that
    decay, so every consumer of them sees it; ``decay`` (ones without leakage) is kept
    for the independent check, which integrates the plant with the decaying voltage.
    """

    name: str
    kind: str  # one of MODE_KINDS (drawing colour; a "charge" mode closes the supply); "level": Case 1
    A: np.ndarray  # (n_c, n_c)
    b: np.ndarray  # (n_c,)
    G: np.ndarray  # (g, n_c) guard rows, g may be 0
    h: np.ndarray  # (g,)
    supplied: tuple[int, ...] = ()
    span: Span = NO_SPAN
    hold_J: float = 0.0
    decay: Optional[np.ndarray] = None  # (n_c,) factor over the sample; None: no leakage

    def decay_factors(self) -> np.ndarray:
        return np.ones(len(self.b)) if self.decay is None else np.asarray(self.decay, float)

    def apply(self, c: np.ndarray) -> np.ndarray:
        return self.A @ c + self.b

    def allows(self, c: np.ndarray, tol: float = 1e-9) -> bool:
        return bool(np.all(self.G @ c <= self.h + tol)) if self.G.size else True


@dataclass(frozen=True)
class Load:
    """An actuator whose input voltage is circuit node ``node``.

    A robust design (thesis eq 2.14) adds one load per worst-case system on the same
    node, with the same final rows: ``scenario`` names its parameters ("" for the
    actuators of the spec)."""

    name: str
    plant: DiscretePlant
    node: int
    x0: np.ndarray
    final: tuple[FinalRow, ...]
    capacitance: Optional[float]
    leakage: Optional[float] = None
    scenario: str = ""


@dataclass(frozen=True)
class SwitchedTask:
    """Everything the passes and solvers need, for every kind of circuit.

    Objective ``energy``: supply energy, in the convention ``energy_convention``:
      "drawn"      C_i·Vs·(Vs - c_i(k-1)) for each supplied node i (constant-voltage
                   supply, the energy it really delivers);
      "quadratic"  C_i·(Vs² - c_i(k-1)²) (thesis eq 3.12);
    plus, in both, the mode's ``hold_J`` (Vs²/R·Ts per supplied leaky node, eq 3.13).
    Objective ``final``: ``sense`` the value of node ``objective_node`` at step N-1
    (the last input; eq 3.20 maximises the final storage voltage).
    Objective ``switches``: number of mode changes.
    Objective ``error``: sum_i w_i (s_i(N) - target_i)² over the weighted final rows of
    the actuators (eq 2.9 with weights, eq 4.17); no per-step part.
    ``charge_limit`` bounds the *closings of the supply switch*: steps whose mode is a
    charge mode while the previous mode was not (the intended reading of eq 3.21).
    ``node_bounds`` (lo, hi) per node, when given, replaces the derived interval bounds
    (only for studies of big-M choices; the derived ones are always valid).
    """

    name: str
    node_names: tuple[str, ...]
    capacitances: np.ndarray  # (n_c,) F
    supply: float  # V
    modes: tuple[Mode, ...]
    graph: ModeGraph  # over mode names; graph[a][b]: b may follow a, with the edge's attributes
    initial_mode: str
    c0: np.ndarray  # (n_c,) circuit state before step 0
    loads: tuple[Load, ...]
    steps: int
    Ts: float
    objective: str = "energy"  # an Objective (or its value)
    sense: str = "minimize"
    objective_node: Optional[int] = None
    energy_convention: str = "drawn"
    charge_limit: Optional[int] = None
    node_bounds: Optional[tuple[np.ndarray, np.ndarray]] = None
    circuit: str = ""
    spans: dict = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self):
        object.__setattr__(self, "objective", Objective(self.objective))

    # ------------------------------------------------------------------ facts
    @cached_property
    def is_finite_state(self) -> bool:
        """Every mode map is constant (A_m = 0): the circuit state after a step depends
        only on the mode (a circuit with fixed levels, thesis Case 1)."""
        return all(not np.any(m.A) for m in self.modes)

    @property
    def actuators(self) -> tuple[Load, ...]:
        """The loads of the spec's actuators (robust scenarios left out)."""
        return tuple(ld for ld in self.loads if not ld.scenario)

    @property
    def scenarios(self) -> tuple[Load, ...]:
        """The loads a robust design added, one per worst-case system and actuator."""
        return tuple(ld for ld in self.loads if ld.scenario)

    def mode_values(self) -> np.ndarray:
        """(M, n_c): the circuit state each mode leaves, c = b_m (finite-state tasks)."""
        assert self.is_finite_state, "mode_values needs A_m = 0 for every mode"
        return np.array([m.b for m in self.modes], float).reshape(len(self.modes), self.n_nodes)

    @property
    def n_nodes(self) -> int:
        return len(self.node_names)

    @property
    def mode_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.modes)

    @property
    def horizon(self) -> float:
        return self.steps * self.Ts

    def mode_index(self, name: str) -> int:
        return self.mode_names.index(name)

    def successors(self) -> list[list[int]]:
        """succ[a] = indices of the modes that may follow mode a."""
        pos = {n: i for i, n in enumerate(self.mode_names)}
        return [sorted(pos[b] for b in self.graph[m.name]) for m in self.modes]

    def is_charge(self, m: int) -> bool:
        return self.modes[m].kind == "charge"

    def edges(self) -> list[tuple[int, int, dict]]:
        """Allowed transitions as (from index, to index, attributes) in a deterministic
        order; the attributes always hold ``energy_J``, ``charges`` and ``switch``."""
        return [(a, b, dict(d)) for (a, b), d in sorted(self._edge_table.items())]

    def edge(self, a: int, b: int) -> dict:
        """The attributes of the edge a -> b (``energy_J``, ``charges``, ``switch``, ...)."""
        return self._edge_table[(a, b)]

    @cached_property
    def _edge_table(self) -> dict:
        """{(a, b): attributes}; an edge without them (a graph built by hand) gets the
        mode-circuit defaults: no constant energy, closes the supply when it enters a
        charge mode from another kind, switches when a != b."""
        pos = {n: i for i, n in enumerate(self.mode_names)}
        table = {}
        for u, v, d in ((u, v, d) for u in self.graph for v, d in self.graph[u].items()):
            a, b = pos[u], pos[v]
            table[(a, b)] = {**d, "energy_J": float(d.get("energy_J", 0.0)),
                             "charges": int(d.get("charges", self.is_charge(b) and not self.is_charge(a))),
                             "switch": int(d.get("switch", a != b))}
        return table

    # ---------------------------------------------------------- costs and runs
    def energy_weights(self) -> np.ndarray:
        """W (M, n_c): the supply energy of entering mode m from c(k-1) is
        W[m] @ energy_terms(c(k-1)); nonzero only on the nodes mode m supplies."""
        return self._energy_weights.copy()

    @cached_property
    def _energy_weights(self) -> np.ndarray:
        W = np.zeros((len(self.modes), self.n_nodes))
        per_node = self.capacitances * (1.0 if self.energy_convention == "quadratic" else self.supply)
        for m, mode in enumerate(self.modes):
            for i in mode.supplied:
                W[m, i] += per_node[i]
        return W

    def energy_terms(self, c_prev: np.ndarray) -> np.ndarray:
        """Per node (any leading shape): Vs - c ("drawn", weight C·Vs) or Vs² - c²
        ("quadratic", eq 3.12, weight C)."""
        vs = self.supply
        return vs**2 - c_prev**2 if self.energy_convention == "quadratic" else vs - c_prev

    def hold_energies(self) -> np.ndarray:
        """(M,) supply energy of holding mode m's supplied nodes for one sample against
        their leakage (eq 3.13; zero without leakage)."""
        return np.array([mode.hold_J for mode in self.modes], float)

    def charge_energy(self, m: int, c_prev: np.ndarray) -> float:
        """Supply energy of the charging when mode m is entered from c_prev (no hold)."""
        return float(self._energy_weights[m] @ self.energy_terms(np.asarray(c_prev, float)))

    def step_energy(self, prev_mode: int, m: int, c_prev: np.ndarray) -> float:
        """Supply energy of step k in mode m, entered from ``prev_mode`` with circuit
        state c_prev: the edge's constant, the charging in the state (the docstring's
        conventions) and the hold against leakage over the sample."""
        return self.edge(prev_mode, m)["energy_J"] + self.charge_energy(m, c_prev) + self.modes[m].hold_J

    def closes_supply(self, prev_mode: int, m: int) -> bool:
        """Does the edge prev_mode -> m close the supply switch (a charging, eq 3.21)?"""
        return bool(self.edge(prev_mode, m)["charges"])

    def run(self, modes) -> np.ndarray:
        """Circuit states c(0..N-1) for a mode sequence (rows), from c0. Guards are not
        checked here; see :meth:`legal`."""
        c, out = self.c0.astype(float), []
        for m in modes:
            c = self.modes[int(m)].apply(c)
            out.append(c)
        return np.array(out).reshape(len(out), self.n_nodes)

    def legal(self, modes) -> bool:
        """Does the sequence follow the mode graph and every guard?"""
        succ = self.successors()
        prev, c = self.mode_index(self.initial_mode), self.c0.astype(float)
        for m in map(int, modes):
            if m not in succ[prev] or not self.modes[m].allows(c):
                return False
            c, prev = self.modes[m].apply(c), m
        return True

    def objective_value(self, modes) -> float:
        """The objective of a sequence in physical units, recounted on the circuit maps
        (the last value of ``objective_node`` for "final"; c0's with no steps)."""
        if self.objective == "final":
            return float(self.run(modes)[-1, self.objective_node]) if len(modes) \
                else float(self.c0[self.objective_node])
        if self.objective == "error":
            return float(self.final_error(self.final_signals(modes, self.actuators)))
        cost = self.sequence_cost(modes)
        return float(cost["switches"] if self.objective == "switches" else cost["energy_J"])

    def final_signals(self, modes, loads=None) -> np.ndarray:
        """The final lines' signals of ``loads`` (default: every load) under a sequence
        (eq 2.7: the free response plus the node's inputs through Phi), in load then
        line order."""
        loads = self.loads if loads is None else tuple(loads)
        c = self.run(modes) if len(modes) else np.zeros((0, self.n_nodes))
        out = []
        for ld in loads:
            phi, free = self.input_map(ld), self.free_response(ld)
            s = free + (phi @ c[:, ld.node] if len(modes) else 0.0)
            out += [s[row.signal] for row in ld.final]
        return np.array(out, float)

    @property
    def error_rows(self) -> tuple[FinalRow, ...]:
        """The actuators' final lines that enter ``minimize error`` (those with a weight),
        in load then line order."""
        return tuple(r for ld in self.actuators for r in ld.final if r.weight is not None)

    def final_error(self, line_signals: np.ndarray) -> float:
        """sum_i w_i (s_i(N) - target_i)² (eq 2.9 with weights, eq 4.17) of the actuators'
        final-line signals (as :meth:`final_signals` of :attr:`actuators` returns them);
        0 without weighted lines."""
        rows = [r for ld in self.actuators for r in ld.final]
        s = np.asarray(line_signals, float)
        return float(sum(r.weight * (s[i] - r.target) ** 2
                         for i, r in enumerate(rows) if r.weight is not None))

    def sequence_cost(self, modes) -> dict:
        """Energy (in the task's convention), closings of the supply switch and mode
        changes of a sequence, recounted from the circuit maps."""
        prev, c = self.mode_index(self.initial_mode), self.c0.astype(float)
        energy, closings, changes = 0.0, 0, 0
        for m in map(int, modes):
            energy += self.step_energy(prev, m, c)
            closings += int(self.closes_supply(prev, m))
            changes += int(m != prev)
            c, prev = self.modes[m].apply(c), m
        return {"energy_J": energy, "charges": closings, "switches": changes}

    def leakage_notes(self) -> list[str]:
        """One line per leaky actuator node: how fast it discharges while floating and
        what the supply pays per sample while connected (docs/energy.md, "Case 2")."""
        out = []
        for ld in self.loads:
            if not ld.leakage:
                continue
            tau = ld.leakage * float(self.capacitances[ld.node])
            out.append(f"leakage {ld.leakage:g} Ohm on node {self.node_names[ld.node]} "
                       f"(R·C = {tau:.4g} s): a floating node keeps exp(-Ts/RC) = "
                       f"{np.exp(-self.Ts / tau):.6g} of its voltage per sample, the plant "
                       f"sees its end-of-sample voltage; holding it at the supply costs "
                       f"{self.supply**2 / ld.leakage * self.Ts:.4g} J per sample (eq 3.13)")
        return out

    def input_map(self, load: Load) -> np.ndarray:
        """Phi (m, N) of one load: final-signal contribution per volt at step k (eq 2.7)."""
        A, B, N = load.plant.A, load.plant.B, self.steps
        cols, v = np.empty((A.shape[0], N)), B.copy()
        for k in range(N - 1, -1, -1):
            cols[:, k] = v
            v = A @ v
        return load.plant.S @ cols

    def free_response(self, load: Load) -> np.ndarray:
        """The final signals of one load with every input at 0 V: S A^N x0."""
        return load.plant.S @ np.linalg.matrix_power(load.plant.A, self.steps) @ load.x0

    def input_maps(self) -> list[np.ndarray]:
        """Per load, Phi (m, N): final-signal contribution per volt at step k (eq 2.7)."""
        return [self.input_map(ld) for ld in self.loads]

    def free_responses(self) -> list[np.ndarray]:
        """Per load, the final signals with every input at 0 V: S A^N x0."""
        return [self.free_response(ld) for ld in self.loads]

"""The discrete problem for circuits with a continuous state (thesis Case 2, eqs 3.16-3.18).

A *mode circuit* has nodes (capacitor voltages: the actuator u, the storage us, a
second actuator, ...) collected in the circuit state c. At every step exactly one mode
is active (eq 3.18) and maps the state affinely,

    c(k) = A_m c(k-1) + b_m            (eqs 3.16-3.17, one (A_m, b_m) per w_m),

provided the mode's guard G_m c(k-1) <= h_m holds (a diode only conducts one way).
Which mode may follow which is a networkx DiGraph over mode names. Actuator ``load``
j is driven by node ``loads[j].node``: its plant sees u_j(k) = c_node(k) for the
whole sample k.

This is the input of the Case-2 reformulation passes (``pzc.lower.modes``),
of the exact dynamic program (the ``enumerate`` back end) and of the independent
check. Everything is in SI units; nothing here imports a solver.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Optional

import networkx as nx
import numpy as np

from pzc.task.plant import DiscretePlant, FinalRow
from pzc.diagnostics import NO_SPAN, Span

MODE_KINDS = ("charge", "recover", "hold", "drain")
ENERGY_CONVENTIONS = ("drawn", "quadratic")
MODE_OBJECTIVES = ("energy", "switches", "final")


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
    kind: str  # one of MODE_KINDS (drawing colour and the meaning of a "charging")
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
    """An actuator whose input voltage is circuit node ``node``."""

    name: str
    plant: DiscretePlant
    node: int
    x0: np.ndarray
    final: tuple[FinalRow, ...]
    capacitance: float
    leakage: Optional[float] = None


@dataclass(frozen=True)
class ModeTask:
    """Everything the Case-2 passes and solvers need.

    Objective ``energy``: supply energy, in the convention ``energy_convention``:
      "drawn"      C_i·Vs·(Vs - c_i(k-1)) for each supplied node i (constant-voltage
                   supply, the energy it really delivers);
      "quadratic"  C_i·(Vs² - c_i(k-1)²) (thesis eq 3.12);
    plus, in both, the mode's ``hold_J`` (Vs²/R·Ts per supplied leaky node, eq 3.13).
    Objective ``final``: ``sense`` the value of node ``objective_node`` at step N-1
    (the last input; eq 3.20 maximises the final storage voltage).
    Objective ``switches``: number of mode changes.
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
    graph: nx.DiGraph  # over mode names; edge a -> b: b may follow a
    initial_mode: str
    c0: np.ndarray  # (n_c,) circuit state before step 0
    loads: tuple[Load, ...]
    steps: int
    Ts: float
    objective: str = "energy"  # one of MODE_OBJECTIVES
    sense: str = "minimize"
    objective_node: Optional[int] = None
    energy_convention: str = "drawn"
    charge_limit: Optional[int] = None
    node_bounds: Optional[tuple[np.ndarray, np.ndarray]] = None
    circuit: str = ""
    spans: dict = field(default_factory=dict, compare=False, hash=False)

    # ------------------------------------------------------------------ facts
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
        return [sorted(pos[b] for b in self.graph.successors(m.name)) for m in self.modes]

    def is_charge(self, m: int) -> bool:
        return self.modes[m].kind == "charge"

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

    def step_energy(self, m: int, c_prev: np.ndarray) -> float:
        """Supply energy of step k in mode m from circuit state c_prev: the charging
        (the docstring's conventions) plus the hold against leakage over the sample;
        zero for modes that connect nothing to the supply."""
        return self.charge_energy(m, c_prev) + self.modes[m].hold_J

    def closes_supply(self, prev_mode: int, m: int) -> bool:
        """Entering a charge mode from a non-charge mode closes the supply switch."""
        return self.is_charge(m) and not self.is_charge(prev_mode)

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
        cost = self.sequence_cost(modes)
        return float(cost["switches"] if self.objective == "switches" else cost["energy_J"])

    def final_signals(self, modes) -> np.ndarray:
        """Every load's final lines' signals under a sequence (eq 2.7: the free response
        plus the node's inputs through Phi), in load then line order."""
        c = self.run(modes) if len(modes) else np.zeros((0, self.n_nodes))
        out = []
        for ld, phi, free in zip(self.loads, self.input_maps(), self.free_responses()):
            s = free + (phi @ c[:, ld.node] if len(modes) else 0.0)
            out += [s[row.signal] for row in ld.final]
        return np.array(out, float)

    def sequence_cost(self, modes) -> dict:
        """Energy (in the task's convention), closings of the supply switch and mode
        changes of a sequence, recounted from the circuit maps."""
        prev, c = self.mode_index(self.initial_mode), self.c0.astype(float)
        energy, closings, changes = 0.0, 0, 0
        for m in map(int, modes):
            energy += self.step_energy(m, c)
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

    def input_maps(self) -> list[np.ndarray]:
        """Per load, Phi (m, N): final-signal contribution per volt at step k (eq 2.7)."""
        out = []
        for load in self.loads:
            A, B, N = load.plant.A, load.plant.B, self.steps
            cols, v = np.empty((A.shape[0], N)), B.copy()
            for k in range(N - 1, -1, -1):
                cols[:, k] = v
                v = A @ v
            out.append(load.plant.S @ cols)
        return out

    def free_responses(self) -> list[np.ndarray]:
        """Per load, the final signals with every input at 0 V: S A^N x0."""
        return [load.plant.S @ np.linalg.matrix_power(load.plant.A, self.steps) @ load.x0
                for load in self.loads]

"""The discrete problem: sampled plant + switch automaton + horizon + objective.

This is what the semantic model becomes after discretisation (``discretize.py``) and
automaton construction (``automaton.py``), and what the reformulation passes lower to
the IR. Structured solvers (the ``enumerate`` back end, the infeasibility diagnosis)
work on it directly, because they exploit the automaton rather than a matrix.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import networkx as nx
import numpy as np

from pzc.diagnostics import NO_SPAN, Span


@dataclass(frozen=True)
class DiscretePlant:
    """x(k+1) = A x(k) + B u(k) with u in volts; named signals s = S x.

    For physical actuators and discrete matrices S is the identity (the signals are the
    states). For transfer functions the state is chosen so that S is the identity when
    the numerator is a constant; with zeros S picks y and its well-defined derivatives.
    ``Ac``/``Bc`` keep the continuous model (None for discrete-only actuators) so the
    independent check can integrate the ODE instead of reusing A and B.
    """

    A: np.ndarray  # (n, n)
    B: np.ndarray  # (n,)
    Ts: float  # s
    S: np.ndarray  # (m, n)
    signal_names: tuple[str, ...]
    signal_units: tuple[str, ...]
    Ac: Optional[np.ndarray] = None
    Bc: Optional[np.ndarray] = None
    note: str = ""  # how it was obtained, e.g. "ZOH of eq 2.1 at 0.1 ms"

    @property
    def order(self) -> int:
        return int(self.A.shape[0])

    def signal_index(self, name: str) -> int:
        return self.signal_names.index(name)


@dataclass(frozen=True)
class FinalRow:
    """lo <= S[signal] x(N) <= hi, from a ``final`` line of the task.

    ``tolerance`` is ``math.inf`` for a target-only line (``final theta 0.3 rad`` under
    ``minimize error``): lo/hi are then -inf/+inf and the line is no constraint.
    ``weight`` is the SI weight w of the term w (s - target)² of ``minimize error``
    (thesis eq 2.9 with weights, eq 4.17); None for the other objectives.
    """

    signal: int
    target: float
    tolerance: float
    span: Span = NO_SPAN
    weight: Optional[float] = None

    @property
    def is_box(self) -> bool:
        """A hard constraint (finite tolerance), not a target only."""
        return bool(np.isfinite(self.tolerance))

    @property
    def lo(self) -> float:
        return self.target - self.tolerance

    @property
    def hi(self) -> float:
        return self.target + self.tolerance


@dataclass(frozen=True)
class Scenario:
    """Another system the sequence must also bring into the final boxes (thesis eq 2.14):
    a worst case found by :mod:`pzc.analysis.robust`; ``label`` names its parameters."""

    plant: DiscretePlant
    x0: np.ndarray
    label: str = ""


@dataclass(frozen=True)
class DiscreteTask:
    """Everything the passes need; arrays in SI units.

    ``graph`` is a networkx DiGraph over level names (see ``automaton.py``): node
    attribute ``voltage`` (V) and ``hold_J`` (energy to hold the level for one sample,
    eq 2.6); edge attributes ``kind`` ("charge", "drain", "hold"), ``energy_J`` (supply
    energy of taking the edge once), ``charges`` (1 for an externally powered
    charging, else 0) and ``switch`` (1 when the level changes). Self-loops are the
    holds. ``levels`` fixes the order of the nodes, so IR dumps are deterministic.
    """

    name: str
    plant: DiscretePlant
    graph: nx.DiGraph
    levels: tuple[str, ...]
    initial_level: str
    steps: int
    x0: np.ndarray
    final: tuple[FinalRow, ...]
    objective: str  # "energy" | "switches" | "error"
    charge_limit: Optional[int] = None
    capacitance: Optional[float] = None
    leakage: Optional[float] = None
    supply: float = 0.0
    actuator: str = ""
    circuit: str = ""
    energy_convention: str = "drawn"  # "drawn" C·Vs·Δu or "quadratic" eq 3.12
    scenarios: tuple = ()  # Scenario per worst-case system: the same final boxes (eq 2.14)
    spans: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def voltages(self) -> np.ndarray:
        return np.array([self.graph.nodes[lv]["voltage"] for lv in self.levels], dtype=float)

    @property
    def horizon(self) -> float:
        return self.steps * self.plant.Ts

    def edges(self) -> list[tuple[int, int, dict]]:
        """Allowed transitions (holds included) as (from index, to index, attributes),
        in a deterministic order."""
        pos = {lv: i for i, lv in enumerate(self.levels)}
        out = [(pos[a], pos[b], d) for a, b, d in self.graph.edges(data=True)]
        return sorted(out, key=lambda e: (e[0], e[1]))

    def step_cost(self, data: dict, to_level: int) -> float:
        """Objective contribution of taking edge ``data`` into ``to_level`` at one step.

        ``minimize error`` has no per-step part (0): its value is a function of the
        whole sequence through the final state, see :meth:`final_error`."""
        if self.objective == "switches":
            return float(data["switch"])
        if self.objective == "error":
            return 0.0
        hold = self.graph.nodes[self.levels[to_level]]["hold_J"]
        return float(data["energy_J"]) + float(hold)

    @property
    def error_rows(self) -> tuple[FinalRow, ...]:
        """The final lines that enter ``minimize error`` (those with a weight)."""
        return tuple(r for r in self.final if r.weight is not None)

    def final_error(self, signals: np.ndarray) -> np.ndarray:
        """sum_i w_i (s_i(N) - target_i)² (eq 2.9 with weights, eq 4.17) of the final
        signal vector(s) ``signals`` (shape (m,) or (P, m)); 0 without weighted lines."""
        s = np.asarray(signals, dtype=float)
        rows = self.error_rows
        if not rows:
            return np.zeros(s.shape[:-1]) if s.ndim > 1 else np.float64(0.0)
        idx = np.array([r.signal for r in rows], dtype=int)
        t = np.array([r.target for r in rows], dtype=float)
        w = np.array([r.weight for r in rows], dtype=float)
        return np.sum(w * (s[..., idx] - t) ** 2, axis=-1)

    def free_response(self) -> np.ndarray:
        """Signals at step N with every input at 0 V: S A^N x0."""
        return self.plant.S @ np.linalg.matrix_power(self.plant.A, self.steps) @ self.x0

    def input_map(self) -> np.ndarray:
        """Phi (m, N): signal contribution per volt applied at step k, S A^(N-k-1) B (eq 2.7)."""
        A, B, N = self.plant.A, self.plant.B, self.steps
        cols = np.empty((A.shape[0], N))
        v = B.copy()
        for k in range(N - 1, -1, -1):
            cols[:, k] = v
            v = A @ v
        return self.plant.S @ cols

    def signal_range(self, signal: int) -> tuple[float, float]:
        """Exact min and max of a signal at step N over all legal level sequences.

        The signal is linear in the per-step inputs (eq 2.7), so a backward dynamic
        program over the automaton gives both extremes exactly (charge limit ignored).
        """
        phi = self.input_map()[signal]
        V = self.voltages
        L = len(self.levels)
        succ = [[b for a2, b, _ in self.edges() if a2 == a] for a in range(L)]
        lo_next, hi_next = np.zeros(L), np.zeros(L)  # value-to-go after the last step
        for k in range(self.steps - 1, -1, -1):
            lo_in, hi_in = phi[k] * V + lo_next, phi[k] * V + hi_next  # entering b at k
            lo_next = np.array([min((lo_in[b] for b in succ[a]), default=np.inf) for a in range(L)])
            hi_next = np.array([max((hi_in[b] for b in succ[a]), default=-np.inf) for a in range(L)])
        init = self.levels.index(self.initial_level)
        free = self.free_response()[signal]
        return float(free + lo_next[init]), float(free + hi_next[init])

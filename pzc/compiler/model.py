"""The semantic model: names resolved, units checked, every value a float in SI units.

This is the output of :func:`pzc.compiler.semantic.analyse` and the input of the
discretisation and automaton stages. Every element keeps the :class:`Span` of the
source text it came from so later stages (big-M audits, infeasibility diagnoses) can
point back at the ``.pzs`` line.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Union

from pzc.diagnostics import NO_SPAN, Span


@dataclass(frozen=True)
class SignalInfo:
    """A named state (or output derivative) of an actuator and its SI unit text."""

    name: str
    unit: str  # e.g. "rad", "rad/s", "V", "V/s"


@dataclass(frozen=True)
class Electrical:
    """The actuator seen as a capacitive load (thesis eqs 2.5-2.6)."""

    capacitance: Optional[float] = None  # F; None when the spec gives none
    leakage: Optional[float] = None  # Ohm; None means no resistive holding loss
    capacitance_span: Span = NO_SPAN


@dataclass(frozen=True)
class PhysicalActuator:
    """J θ'' + b θ' + k θ = G u (thesis eq 2.1); states theta [rad], omega [rad/s]."""

    name: str
    inertia: float  # kg m^2
    damping: float  # N m s / rad
    stiffness: float  # N m / rad
    gain: float  # N m / V
    electrical: Electrical = Electrical()
    span: Span = NO_SPAN


@dataclass(frozen=True)
class TransferActuator:
    """y(s)/u(s) = num(s)/den(s), u in volts (thesis eq 2.15, 2.16).

    Coefficients are highest power first (numpy.polyfit order). ``output_unit`` is the
    unit of y in SI text (e.g. "V" or "rad").
    """

    name: str
    num: tuple[float, ...]
    den: tuple[float, ...]
    output_unit: str
    electrical: Electrical = Electrical()
    span: Span = NO_SPAN


@dataclass(frozen=True)
class DiscreteActuator:
    """x(k+1) = A x(k) + B u(k), u in volts, already sampled at ``sample`` seconds."""

    name: str
    A: tuple[tuple[float, ...], ...]
    B: tuple[float, ...]
    sample: float  # s
    states: tuple[SignalInfo, ...]
    electrical: Electrical = Electrical()
    span: Span = NO_SPAN


Actuator = Union[PhysicalActuator, TransferActuator, DiscreteActuator]


@dataclass(frozen=True)
class Level:
    name: str
    voltage: float  # V
    span: Span = NO_SPAN


EDGE_KINDS = ("charge", "drain")


@dataclass(frozen=True)
class Edge:
    """A switch action between two levels. ``charge`` draws energy from the supply."""

    source: str
    target: str
    kind: str
    span: Span = NO_SPAN


@dataclass(frozen=True)
class Circuit:
    """A switch automaton. Holding the present level is always allowed."""

    name: str
    supply: float  # V
    levels: tuple[Level, ...]
    edges: tuple[Edge, ...]
    initial: str  # level the circuit is in before step 0 (default: lowest voltage)
    span: Span = NO_SPAN

    def level(self, name: str) -> Level:
        return next(lv for lv in self.levels if lv.name == name)


@dataclass(frozen=True)
class StartValue:
    signal: str
    value: float  # SI
    span: Span = NO_SPAN


@dataclass(frozen=True)
class FinalBox:
    """target - tolerance <= signal(N) <= target + tolerance."""

    signal: str
    target: float
    tolerance: float
    span: Span = NO_SPAN


OBJECTIVES = ("energy", "switches")


@dataclass(frozen=True)
class Objective:
    kind: str  # one of OBJECTIVES
    sense: str = "minimize"
    span: Span = NO_SPAN


@dataclass(frozen=True)
class Task:
    name: str
    actuator: str
    circuit: str
    sample: float  # s
    steps: int  # N, number of inputs; states x(0..N)
    start: tuple[StartValue, ...]
    final: tuple[FinalBox, ...]
    objective: Objective
    charge_limit: Optional[int] = None
    charge_limit_span: Span = NO_SPAN
    span: Span = NO_SPAN
    spans: dict = field(default_factory=dict, compare=False, hash=False)  # field name -> Span


@dataclass(frozen=True)
class Spec:
    """A whole checked .pzs file. Dicts keep the order of declaration."""

    file: str
    source: str
    actuators: dict
    circuits: dict
    tasks: dict
    parse_s: float = field(default=0.0, compare=False)  # time to parse and check, seconds

    def task(self, name: Optional[str] = None) -> Task:
        """The named task, or the only/first one when no name is given."""
        if name is None:
            return next(iter(self.tasks.values()))
        return self.tasks[name]

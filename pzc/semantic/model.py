"""The semantic model: names resolved, units checked, every value a float in SI units.

This is the output of :func:`pzc.semantic.analyser.analyse` and the input of the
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
    ranges: tuple = ()  # ParameterRange per uncertain field (thesis 2.5.1); values above are nominal


@dataclass(frozen=True)
class ParameterRange:
    """An uncertain actuator field: the true value lies in [lo, hi] (SI), nominal inside."""

    field: str  # inertia | damping | stiffness | gain
    nominal: float
    lo: float
    hi: float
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
    """A fixed actuator voltage. ``computed`` = (action, source level) for a level the
    recovery loop produces (``level i1 after transfer from on``); its voltage depends
    on the actuator's capacitance and is filled in by the automaton builder."""

    name: str
    voltage: Optional[float]  # V; None while computed
    span: Span = NO_SPAN
    computed: Optional[tuple[str, str]] = None


EDGE_KINDS = ("charge", "drain", "transfer", "return")
LEVEL_ACTIONS = ("transfer", "return")
ENERGY_CONVENTIONS = ("drawn", "quadratic")


@dataclass(frozen=True)
class Components:
    """The charge-recovery loop (thesis Fig 3.1): storage capacitance, inductance, series
    (switch + diode) resistance and diode drop. The actuator's capacitance comes from
    the actuator. None = not given."""

    storage: Optional[float] = None  # F
    inductance: Optional[float] = None  # H
    resistance: float = 0.0  # Ohm
    diode: float = 0.0  # V
    span: Span = NO_SPAN  # the first component line
    resistance_span: Span = NO_SPAN  # the `resistance` line, where an overdamped loop is reported

    @property
    def has_loop(self) -> bool:
        return self.inductance is not None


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
    components: Components = Components()

    def level(self, name: str) -> Level:
        return next(lv for lv in self.levels if lv.name == name)


@dataclass(frozen=True)
class Node:
    """A capacitor voltage of a mode circuit; capacitance None = the attached actuator's."""

    name: str
    capacitance: Optional[float] = None
    span: Span = NO_SPAN


@dataclass(frozen=True)
class ModeAssign:
    """node(k) = expr, an affine expression of the nodes at k-1 (checked); kept as the
    AST expression because ``mu`` depends on capacitances known only per task."""

    target: str
    expr: object  # pzc.grammar.ast.Expr
    span: Span = NO_SPAN


@dataclass(frozen=True)
class ModeExchange:
    """The resonant exchange from node ``source`` into node ``target`` (eqs 3.6-3.9)."""

    source: str
    target: str
    span: Span = NO_SPAN


MODE_KINDS = ("charge", "recover", "hold", "drain")


@dataclass(frozen=True)
class ModeDef:
    name: str
    kind: str  # one of MODE_KINDS
    statements: tuple  # ModeAssign | ModeExchange; unassigned nodes hold their value
    span: Span = NO_SPAN


@dataclass(frozen=True)
class ModeCircuit:
    """A Case-2 circuit (eqs 3.16-3.18): nodes, modes, which mode may follow which
    (``successors`` None = any mode may follow any mode) and the mode before step 0."""

    name: str
    supply: float
    components: Components
    nodes: tuple[Node, ...]
    modes: tuple[ModeDef, ...]
    successors: Optional[dict]  # mode name -> tuple of mode names
    initial: str
    span: Span = NO_SPAN

    def node_index(self, name: str) -> int:
        return [n.name for n in self.nodes].index(name)


@dataclass(frozen=True)
class StartValue:
    signal: str
    value: float  # SI
    span: Span = NO_SPAN
    owner: str = ""  # actuator name; "" = the task's first actuator, "circuit" = a node
    spread: float = 0.0  # standard deviation of a Gaussian start (SI), ``start theta 0 rad +- SD``


@dataclass(frozen=True)
class FamilyBound:
    """lo <= signal <= hi (SI) at every decision of an on-board law (``family``)."""

    signal: str
    lo: float
    hi: float
    span: Span = NO_SPAN
    owner: str = ""  # actuator name; "" = the task's first actuator, "circuit" = a node


@dataclass(frozen=True)
class FamilyMargin:
    """How far a disturbance may move ``signal`` of actuator ``owner`` in one step (SI), or,
    for ``signal`` "offset", how far it may offset the plant's input (V) (``margin``)."""

    signal: str
    value: float
    span: Span = NO_SPAN
    owner: str = ""


@dataclass(frozen=True)
class Family:
    """The ``family`` block: the box of states the on-board law of ``pzc codegen`` must
    handle at its first decision, one bound per actuator state and circuit node, and the
    per-step margins that widen the tube of the later decisions."""

    bounds: tuple[FamilyBound, ...]
    span: Span = NO_SPAN
    margins: tuple[FamilyMargin, ...] = ()


@dataclass(frozen=True)
class FinalBox:
    """target - tolerance <= signal(N) <= target + tolerance."""

    signal: str
    target: float
    tolerance: float  # inf for a target only (``final theta 0.1 rad`` with ``minimize error``)
    span: Span = NO_SPAN
    owner: str = ""  # actuator name; "" = the task's first actuator
    weight: Optional[float] = None  # SI weight of (signal - target)² for ``minimize error``


OBJECTIVES = ("energy", "switches", "error")


@dataclass(frozen=True)
class Objective:
    kind: str  # one of OBJECTIVES, or "final" (a node's last value, eq 3.20)
    sense: str = "minimize"
    span: Span = NO_SPAN
    node: Optional[str] = None  # for kind "final"


@dataclass(frozen=True)
class Disturbance:
    """What ``pzc simulate`` applies to the plant unless the command line says otherwise:
    a constant input offset (V) and process noise (std per named signal, SI) with a seed."""

    offset: float = 0.0  # V
    noise: tuple = ()  # StartValue per signal: its standard deviation
    seed: Optional[int] = None
    span: Span = NO_SPAN
    input_noise: float = 0.0  # V: std of Gaussian noise on the input (w through B, thesis eq 4.1)


@dataclass(frozen=True)
class Sensor:
    """``sensor SIG NOISE``: a measured signal and its noise standard deviation (SI)."""

    signal: str
    noise: float
    span: Span = NO_SPAN
    owner: str = ""


@dataclass(frozen=True)
class Sensing:
    """A sensor-scheduling task (thesis chapter IV): ``measurements`` measurement times
    and ``updates`` <= measurements input updates, each ``delay`` steps after its
    measurement, checked by a Monte Carlo of ``montecarlo`` samples."""

    sensors: tuple[Sensor, ...]
    measurements: int = 1
    updates: int = 1
    delay: int = 0  # steps
    montecarlo: int = 1000
    span: Span = NO_SPAN


@dataclass(frozen=True)
class Robust:
    """``robust`` settings for the algorithm of thesis Fig 2.8 (pzc.analysis.robust)."""

    starts: int = 8  # random starts of each worst-case maximisation
    samples: int = 500  # random systems checked after each iteration (and in the final check)
    seed: int = 0
    iterations: int = 10  # most worst-case rounds before giving up
    span: Span = NO_SPAN


ROBUST_SETTINGS = ("starts", "samples", "seed", "iterations")


@dataclass(frozen=True)
class Drive:
    """An actuator of the task and the circuit node driving it (None: the first node)."""

    actuator: str
    node: Optional[str] = None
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
    energy: str = "drawn"  # one of ENERGY_CONVENTIONS
    drives: tuple = ()  # Drive per actuator; empty = just ``actuator`` on the first node
    disturbance: Disturbance = Disturbance()  # for `pzc simulate` (thesis 2.5.3)
    robust: Optional["Robust"] = None  # design for every system in the ranges (thesis 2.5.1)
    sensing: Optional["Sensing"] = None  # sensor scheduling (thesis chapter IV)
    spans: dict = field(default_factory=dict, compare=False, hash=False)  # field name -> Span
    family: Optional[Family] = None  # the on-board law's box of states (`pzc codegen`)


@dataclass(frozen=True)
class PowerSystem:
    """A ``power`` block (thesis chapter V, Fig 5.1), SI units. ``solar``, ``battery`` and
    ``gait`` hold the settings given (name -> SI value); unnamed ones take the defaults
    of :mod:`pzc.analysis.power` (fitted to the thesis's data, see docs/power.md)."""

    name: str
    storage: float  # F, each storage capacitor
    window: tuple[float, float]  # V, (Vs_min, Vs_max)
    loss: float = 600e-9  # J, switching loss per actuator charging (thesis 5.3)
    load: float = 1e-9  # F, the actuator capacitance one charging fills
    light: Optional[float] = None  # lux
    solar: Optional[dict] = None
    battery: Optional[dict] = None
    converter: float = 0.20  # boost converter efficiency (thesis 5.4)
    gait: dict = field(default_factory=dict)  # chargings per step, step length
    span: Span = NO_SPAN


@dataclass(frozen=True)
class Gait:
    """A ``gait`` block: the tasks one step performs (a tripod: three legs), how often
    the robot steps and how far, and the power system that feeds it."""

    name: str
    power: str
    rate: float  # steps per second
    length: float  # m per step
    moves: tuple[str, ...]  # task names, one per moving leg
    span: Span = NO_SPAN


@dataclass(frozen=True)
class Spec:
    """A whole checked .pzs file. Dicts keep the order of declaration."""

    file: str
    source: str
    actuators: dict
    circuits: dict
    tasks: dict
    parse_s: float = field(default=0.0, compare=False)  # time to parse and check, seconds
    powers: dict = field(default_factory=dict)  # name -> PowerSystem (thesis chapter V)
    gaits: dict = field(default_factory=dict)  # name -> Gait (thesis 5.2, Fig 5.8)

    def task(self, name: Optional[str] = None) -> Task:
        """The named task, or the only/first one when no name is given."""
        if name is None:
            return next(iter(self.tasks.values()))
        return self.tasks[name]

"""Solution + independent check -> one checked Result, for every kind of task.

Every number in a Result is computed from the solution and the independent check;
``objective`` is what the solver optimised, recomputed in physical units from the
sequence (``energy_J`` and ``charges`` always come from the recount on the mode graph).
The report runs no check and no solver: the pipeline hands it the :class:`Checked`
recount and the :class:`Lowering` summary as data (``pzc.pipeline.finish``).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Optional

import numpy as np

from pzc.ir import Solution, Status
from pzc.task.switched import Objective, SwitchedTask

#: the name of the input panel of :meth:`Result.plot` (beside the signal names)
INPUT_PANEL = "input"

#: the fields held as numpy arrays (lists of numbers in the JSON)
ARRAY_FIELDS = ("input_V", "states", "circuit_V")


@dataclass(eq=False)
class Result:
    """One checked answer. The arrays: ``t`` (s, the N+1 sample times from t0 = 0),
    ``states`` (N+1 x signals, columns ``signal_names``; ``signals`` by name),
    ``input_V`` (N, the input held over step k), ``circuit_V`` (N x nodes, circuits with
    continuous state; ``node_V`` by name) and ``sequence`` (the N mode/level names).
    ``plot()``, ``to_pandas()`` and ``_repr_html_`` show them; ``to_json()`` is the
    CLI's ``--json`` document."""

    task: str
    backend: str
    solver: str
    status: str
    objective: Optional[float]
    objective_unit: str
    energy_J: Optional[float]
    charges: Optional[int]
    switches: Optional[int]
    sequence: list
    input_V: np.ndarray  # (N,) volts: the actuator's input held over step k
    signal_names: list
    signal_units: list
    states: np.ndarray  # (N+1, signals): the named signals at t0..tN
    final: dict
    targets: dict  # signal -> [lo, hi]
    final_inside: dict  # signal -> bool, from the independent check
    checked: bool
    check_method: str
    sample_s: float
    steps: int
    formulation: dict
    coefficient_range: dict
    timings: dict
    solver_objective: Optional[float] = None
    bound: Optional[float] = None
    nodes: Optional[int] = None
    message: str = ""
    diagnosis: Optional[dict] = None
    notes: list = field(default_factory=list)
    energy_convention: str = "drawn"  # "drawn" C·Vs·Δu | "quadratic" C·Δ(u²), eq 3.12
    circuit_nodes: list = field(default_factory=list)  # mode circuits: node names
    circuit_V: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))  # mode circuits: (N, nodes) volts
    metrics: dict = field(default_factory=dict)  # e.g. average_power_W, next_step_power_W
    certificate: Optional[dict] = None  # mode circuits: who proved optimality
    bounds: Optional[dict] = None  # mode circuits: interval bounds behind big-M
    objective_name: str = ""  # e.g. "minimize energy", "maximize final us"
    solver_info: dict = field(default_factory=dict)  # what the back end reports (osqp: method, weights, iterations, gap)
    # ``minimize error``: signal -> {target, weight, value, term} from the independent check
    error_terms: dict = field(default_factory=dict)
    # robust tasks (thesis Fig 2.8): rounds, worst-case systems, Monte Carlo (pzc.analysis.robust.report)
    robust: Optional[dict] = None
    # what the solver libraries warned about this answer: [{source, message}] (pzc.solvers.quiet)
    warnings: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.input_V = _array(self.input_V, None)
        self.states = _array(self.states, len(self.signal_names))
        self.circuit_V = _array(self.circuit_V, len(self.circuit_nodes))

    def __eq__(self, other) -> bool:
        return isinstance(other, Result) and self.to_dict() == other.to_dict()

    def to_dict(self) -> dict:
        d = asdict(self)
        for name in ARRAY_FIELDS:
            d[name] = d[name].tolist()
        return d

    # ------------------------------------------------------------------ arrays
    @property
    def t(self) -> np.ndarray:
        """The sample times in seconds, t0 = 0 to tN = N·Ts (N+1 values)."""
        return np.arange(self.steps + 1) * self.sample_s

    @property
    def signals(self) -> dict:
        """Signal name -> its N+1 values (columns of ``states``; empty without a sequence)."""
        return {name: self.states[:, i] for i, name in enumerate(self.signal_names)}

    @property
    def node_V(self) -> dict:
        """Circuit node name -> its N voltages, held over each step (circuits with
        continuous state; {} on a level circuit, whose node is ``input_V``)."""
        return {name: self.circuit_V[:, i] for i, name in enumerate(self.circuit_nodes)}

    def panel_names(self) -> list:
        """The panels :meth:`plot` can draw: the signals, then ``"input"``."""
        return list(self.signal_names) + [INPUT_PANEL]

    # ------------------------------------------------------------------ views
    def plot(self, ax=None, *, signals=None, path=None):
        """The signals and the input against time (thesis Figs 2.4/2.5) as a matplotlib
        Figure (:func:`pzc.report.figure.plot`): ``ax`` the Axes to draw in, one per
        panel; ``signals`` the panels (names, ``"input"``); ``path`` also saves it."""
        from pzc.report.figure import plot

        return plot(self, path, ax=ax, signals=signals)

    def to_pandas(self):
        """A DataFrame indexed by ``t_s`` (N+1 rows): the signals, then the step that
        starts at t (``mode``, ``input_V`` and, on circuits, ``<node>_V``; empty at tN).
        Needs pandas (the ``pandas`` extra)."""
        from pzc.util.views import pandas

        pd = pandas()
        per_step = lambda v: np.append(v, np.nan) if len(v) else np.full(self.steps + 1, np.nan)  # noqa: E731
        columns = {name: (v if len(v) else np.full(self.steps + 1, np.nan)) for name, v in self.signals.items()}
        columns["mode"] = list(self.sequence) + [None] if self.sequence else [None] * (self.steps + 1)
        columns["input_V"] = per_step(self.input_V)
        for node, v in self.node_V.items():
            columns[f"{node}_V"] = per_step(v)
        return pd.DataFrame(columns, index=pd.Index(self.t, name="t_s"))

    def objective_text(self, micro: str = "u") -> str:
        """The objective with its unit, SI-prefixed where it is joules or volts."""
        from pzc.util.engineering import format_si

        if self.objective is None:
            return "-"
        if self.objective_unit in ("J", "V"):
            return format_si(self.objective, self.objective_unit, micro)
        if self.objective_unit == "switches":
            return f"{self.objective:g} switches"
        return f"{self.objective:.6g} {self.objective_unit}"

    def __repr__(self) -> str:
        from pzc.util.engineering import format_si

        answer = "" if not self.sequence else (
            f", {self.objective_name} = {self.objective_text()}, {self.charges} charging(s), "
            f"{'checked' if self.checked else 'NOT verified'}")
        return (f"<pzc.Result task {self.task!r}: {self.status}{answer}; {self.steps} steps of "
                f"{format_si(self.sample_s, 's')}, backend {self.backend}>")

    def _repr_html_(self) -> str:
        """The notebook's table: status, objective, chargings, final states against their
        boxes, timings."""
        from pzc.util.engineering import format_si
        from pzc.util.views import html_table, mark

        mu = "\u00b5"
        verified = "checked by independent simulation" if self.checked else "NOT verified"
        body = [["status", f"{self.status} ({verified})" if self.sequence else self.status],
                ["objective", f"{self.objective_name}: {self.objective_text(mu)}"]]
        if self.sequence:
            body += [["energy", format_si(self.energy_J, "J", mu)],
                     ["chargings / switches", f"{self.charges} / {self.switches}"]]
        body.append(["horizon", f"{self.steps} steps of {format_si(self.sample_s, 's', mu)}"])
        body.append(["back end", f"{self.backend} ({self.solver})"])
        if self.message:
            body.append(["message", self.message])
        t = self.timings
        body.append(["time", f"parse {t.get('parse_s', 0):.3f} s, compile {t.get('compile_s', 0):.3f} s, "
                             f"solve {t.get('solve_s', 0):.3f} s"])
        table = html_table(f"pzc result: task {self.task}", body)
        if not self.final:
            return table
        finals = []
        for name, unit in zip(self.signal_names, self.signal_units):
            if name in self.final:
                box = self.targets.get(name)
                finals.append([name, f"{self.final[name]:.6g} {unit}",
                               "-" if box is None else f"[{box[0]:.6g}, {box[1]:.6g}]",
                               mark(self.final_inside.get(name)) if box is not None else "-"])
        return table + "\n" + html_table("final states", finals, ["signal", "value", "box", "inside"])

    def to_json(self, indent: int | None = 2) -> str:
        """Strict JSON (pzc.report.strict_json: no Infinity/NaN, ``null`` with a reason)."""
        from pzc.report.strict_json import dumps

        return dumps(self.to_dict(), indent=indent)

    @property
    def ok(self) -> bool:
        robust_ok = self.robust is None or self.robust["status"] == "robust"
        return self.status in (Status.OPTIMAL.value, Status.FEASIBLE.value) and self.checked and robust_ok


def _array(values, columns: Optional[int]) -> np.ndarray:
    """A float copy of ``values``: 1-D, or rows of ``columns`` (no rows without a sequence)."""
    a = np.array(values, dtype=float)
    if columns is None:
        return a.reshape(-1)
    return a.reshape(-1, columns) if a.size else np.empty((0, columns))


def _status(sol: Solution, check) -> str:
    """The Result's status. A back end's FEASIBLE is a candidate: ``feasible`` only when
    the independent simulation verified it, else ``time-limit`` / ``unknown`` (what was
    found is still reported). A proved optimum that fails the check is an ``error``."""
    verified = check is not None and check.ok
    if sol.status == Status.FEASIBLE and not verified:
        return unverified_status(sol).value
    if sol.status == Status.OPTIMAL and check is not None and not check.ok:
        return Status.ERROR.value  # the solver's proof and the independent check disagree
    return sol.status.value


def unverified_status(sol: Solution) -> Status:
    """A solution the independent simulation did not verify, found before a limit
    stopped the solver (``info["limit"]``, set by every back end) or otherwise."""
    return Status.TIME_LIMIT if sol.info.get("limit") == "time" else Status.UNKNOWN


def check_failure_message(sol: Solution, bad: list) -> str:
    """Why the independent check rejects a solver's sequence, worded by what the solver
    claimed: a proved optimum that disagrees, or a candidate found before a limit."""
    where = f"the independent simulation puts {', '.join(bad)} outside the final box"
    if sol.status == Status.OPTIMAL:
        return where
    stopped = f"{sol.solver}: {sol.message}" if sol.message else f"{sol.solver} stopped"
    return f"{stopped}; the sequence it had is not verified ({where})"



@dataclass(frozen=True)
class Checked:
    """What the independent check found for one sequence (pzc.pipeline builds it from
    the check's own result): the recounted costs, the circuit re-run from the mode maps
    and every actuator's signals, the final values integrated from the continuous
    models, and whether they are inside their boxes."""

    energy_J: float
    charges: int
    switches: int
    legal: bool  # the sequence follows the mode graph (and every guard)
    illegal_step: int  # the step where the cost recount met a forbidden edge; -1: none
    circuit: np.ndarray  # (N, n_c) node voltages c(0..N-1)
    signals: np.ndarray  # (N+1, m) every actuator's signals, side by side
    final: dict  # signal label -> value at step N
    inside: dict  # final-line signal label -> inside its box
    ok: bool  # what the status trusts (the boxes; for circuits, legality too)
    method: str
    error: Optional[float] = None  # ``minimize error``: sum w (s(N) - target)²
    state_deviation: Optional[float] = None  # max |solver c - recomputed c|, V
    next_step_power_W: Optional[float] = None  # thesis 3.3.4, repeating the motion


@dataclass(frozen=True)
class Lowering:
    """How the task was compiled, as the Result reports it (pzc.pipeline builds it)."""

    formulation: dict  # transitions, dynamics or products, scaled, passes (, milp)
    coefficient_range: dict
    notes: tuple  # discretisation notes (and, on circuits, leakage)
    circuit_nodes: tuple = ()  # node names shown beside the input (empty: the input is all)
    bounds: Optional[dict] = None  # the interval bounds behind big-M (eq 3.19)


# the unit of a weighted error is the SI unit of w·s² (the semantic stage checks that all
# terms share it); the report names it by what it is
OBJECTIVE_UNITS = {Objective.ENERGY: "J", Objective.SWITCHES: "switches",
                   Objective.ERROR: "SI (sum w·(s - target)²)", Objective.FINAL_NODE: "V"}


def signal_label(task: SwitchedTask, j: int, name: str) -> str:
    """Signals of the first actuator keep their names; others get ``actuator.signal``."""
    return name if j == 0 else f"{task.loads[j].name}.{name}"


def build_result(task: SwitchedTask, backend: str, sol: Solution, sequence, checked: Optional[Checked],
                 lowering: Lowering, diagnosis: Optional[dict], timings: dict) -> Result:
    """The Result of one solve: ``checked`` is None when there is no sequence to report."""
    has = sequence is not None and checked is not None
    names, units, targets = _signals(task)
    circuit = checked.circuit if has else None
    node0 = task.actuators[0].node
    result = Result(
        task=task.name, backend=backend, solver=sol.solver, status=_status(sol, checked),
        objective=_objective(task, checked) if has else None,
        objective_unit=OBJECTIVE_UNITS[task.objective],
        energy_J=float(checked.energy_J) if has else None,
        charges=int(checked.charges) if has else None,
        switches=int(checked.switches) if has else None,
        sequence=[task.modes[int(m)].name for m in sequence] if has else [],
        input_V=circuit[:, node0] if has else [],
        signal_names=names, signal_units=units,
        states=checked.signals if has else [],
        final=checked.final if has else {}, targets=targets,
        final_inside=dict(checked.inside) if has else {},
        checked=bool(has and checked.ok and checked.legal),
        check_method=checked.method if has else "",
        sample_s=task.Ts, steps=task.steps, formulation=lowering.formulation,
        coefficient_range=lowering.coefficient_range,
        timings=timings, solver_objective=sol.objective, bound=sol.bound, nodes=sol.nodes,
        message=_message(sol, checked if has else None), diagnosis=diagnosis,
        notes=list(lowering.notes), energy_convention=task.energy_convention,
        circuit_nodes=list(lowering.circuit_nodes),
        circuit_V=circuit if has and lowering.circuit_nodes else [],
        metrics=_metrics(task, checked) if has else {},
        certificate=_certificate(sol.info.get("certificate")), bounds=lowering.bounds,
        objective_name=_objective_name(task),
        solver_info=_solver_info(sol),
        error_terms=error_terms(task, checked.final if has else None),
        warnings=list(sol.info.get("warnings", [])),
    )
    if has:  # for Result.plot: the trajectory between the samples (not part of the JSON)
        result.continuous = continuous_loads(task, circuit)
    return result


def continuous_loads(task: SwitchedTask, circuit: np.ndarray) -> Optional[list]:
    """[(Ac, Bc, S, x0, inputs over the N steps)] per actuator, from which
    :func:`pzc.report.figure.between_samples` integrates the motion between the samples;
    None when an actuator has no continuous model (given by discrete matrices)."""
    loads = task.actuators
    if any(load.plant.Ac is None for load in loads):
        return None
    return [(load.plant.Ac, load.plant.Bc, load.plant.S, np.asarray(load.x0, dtype=float),
             np.asarray(circuit[:, load.node], dtype=float)) for load in loads]


def _solver_info(sol: Solution) -> dict:
    """What the back end reports, as data; a MIP gap without an incumbent (HiGHS reports
    +inf) says why it has no value (strict JSON writes it as null, pzc.report.strict_json)."""
    info = plain_info({k: v for k, v in sol.info.items() if k not in ("certificate", "warnings")})
    if "mip_gap" in info and not np.isfinite(info["mip_gap"]):
        info["mip_gap_reason"] = "no gap: the solver found no feasible solution to measure it from"
    return info


def _signals(task: SwitchedTask) -> tuple[list, list, dict]:
    """(signal labels, units, final boxes by label) of the actuators, in load order."""
    names, units, targets = [], [], {}
    for j, load in enumerate(task.actuators):
        names += [signal_label(task, j, n) for n in load.plant.signal_names]
        units += list(load.plant.signal_units)
        for r in load.final:
            if r.is_box:
                targets[signal_label(task, j, load.plant.signal_names[r.signal])] = [r.lo, r.hi]
    return names, units, targets


def _objective(task: SwitchedTask, checked: Checked) -> Optional[float]:
    """The task's objective in physical units from the independent recount; None when the
    recount stopped at a forbidden edge (there is no cost to report)."""
    if checked.illegal_step >= 0:
        return None
    if task.objective == Objective.FINAL_NODE:
        return float(checked.circuit[-1, task.objective_node])
    if task.objective == Objective.ERROR:
        return checked.error
    return float(checked.switches if task.objective == Objective.SWITCHES else checked.energy_J)


def _objective_name(task: SwitchedTask) -> str:
    if task.objective == Objective.FINAL_NODE:
        return f"{task.sense} final {task.node_names[task.objective_node]}"
    return f"{task.sense} {task.objective.value}"


def _message(sol: Solution, checked: Optional[Checked]) -> str:
    if checked is not None and checked.illegal_step >= 0:
        return f"the back end returned an illegal transition at step {checked.illegal_step}"
    if checked is not None and not checked.legal:
        return "the back end returned a sequence the mode graph or a guard forbids"
    if checked is not None and not checked.ok:
        return check_failure_message(sol, [s for s, ok in checked.inside.items() if not ok])
    return sol.message


def _metrics(task: SwitchedTask, checked: Checked) -> dict:
    out = {"average_power_W": float(checked.energy_J) / task.horizon}
    if checked.next_step_power_W is not None:
        out["next_step_power_W"] = checked.next_step_power_W
    if checked.state_deviation is not None:
        out["solver_state_deviation_V"] = checked.state_deviation
    return out


def _certificate(cert: Optional[dict]) -> Optional[dict]:
    """The certificate's JSON (pzc.certify), without the solver's raw state."""
    if cert is None:
        return None
    return {k: v for k, v in cert.items() if k != "state"}


def error_terms(task: SwitchedTask, final: Optional[dict]) -> dict:
    """Per weighted final line: target, weight, reached value and its term w (s - t)²
    (values from the independent simulation); {} unless the objective is the error."""
    if task.objective != Objective.ERROR:
        return {}
    out = {}
    for j, load in enumerate(task.actuators):
        for r in load.final:
            if r.weight is None:
                continue
            name = signal_label(task, j, load.plant.signal_names[r.signal])
            value = None if not final else float(final[name])
            term = None if value is None else float(r.weight * (value - r.target) ** 2)
            out[name] = {"target": r.target, "weight": r.weight, "box": r.is_box,
                         "value": value, "term": term}
    return out


def plain_info(info: dict) -> dict:
    """The JSON-friendly part of a Solution's info: numbers, strings, flags and nested
    lists/dicts of them (arrays and objects are left out)."""
    def keep(v):
        if isinstance(v, (bool, int, float, str)) or v is None:
            return True, v
        if isinstance(v, np.generic):
            return True, v.item()
        if isinstance(v, (list, tuple)):
            items = [keep(x) for x in v]
            return all(ok for ok, _ in items), [x for _, x in items]
        if isinstance(v, dict):
            return True, plain_info(v)
        return False, None
    out = {}
    for k, v in (info or {}).items():
        ok, val = keep(v)
        if ok:
            out[str(k)] = val
    return out

"""Closed loop by a shrinking receding horizon (thesis 2.5.3 and 3.3.5), for any circuit.

At step k the controller measures the mechanical state x(k) of every actuator (the
disturbed plant) and knows the circuit state c(k-1) exactly (electrical, and the
circuit maps are deterministic); it re-optimises the remaining N - k steps from there,
applies the first mode of the new sequence, and so on to the end. The open-loop
optimum applied to the same disturbed plant is the comparison. The mechanics see
their node's voltage plus a constant offset and process noise,

    x(k+1) = A x(k) + B (c_node(k) + d) + w(k),     w(k) Gaussian, std per state,

while the circuit itself is not disturbed (the thesis's input disturbance of 2.5.3).
On a circuit with fixed levels (thesis Case 1, ``task.is_finite_state``) c(k) is the
level's voltage, so this is the loop of 2.5.3; with modes it is the loop of 3.3.5.

The loop is written once over :class:`pzc.task.switched.SwitchedTask`: what a re-solve
at step k faces is the nominal task re-targeted to (past modes, c(k-1), x(k))
(:func:`pzc.analysis.receding.resolve_dp.retarget`). Who answers it is the step
solver :func:`step_solver` picks from the back end's declared capabilities:

* a back end that works on the task and proves its answers (the exact DP): it
  solves the re-targeted task itself (:mod:`~pzc.analysis.receding.resolve_dp`);
* a back end that translates the IR: the row shift of one compiled MILP
  (:mod:`~pzc.analysis.receding.resolve_ir`), the lowered form of the same
  re-targeting, kept because a bound change beats a new lowering.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np
import scipy.linalg

from pzc.check import BOX_SLACK
from pzc.analysis.choose import ir_exact_backends, task_exact_backends
from pzc.solvers import SolveOptions, get_backend
from pzc.task.switched import SwitchedTask


@dataclass(frozen=True)
class Disturbance:
    """What the plant sees beyond the model: u + offset_V, and per-step process noise
    with standard deviation ``noise_std`` per state (SI), drawn with ``seed``."""

    offset_V: float = 0.0
    noise_std: Optional[tuple[float, ...]] = None
    seed: Optional[int] = None

    def noise(self, steps: int, order: int) -> np.ndarray:
        """w(k), k = 0..N-1, as an (N, n) array (zeros without noise)."""
        if self.noise_std is None:
            return np.zeros((steps, order))
        std = np.asarray(self.noise_std, float)
        if std.shape != (order,):
            raise ValueError(f"noise needs one standard deviation per state ({order}), got {std.size}")
        return np.random.default_rng(self.seed).normal(size=(steps, order)) * std

    def to_dict(self) -> dict:
        return {"offset_V": self.offset_V,
                "noise_std": None if self.noise_std is None else list(self.noise_std),
                "seed": self.seed}


class RecedingInfeasible(RuntimeError):
    """The nominal (open-loop) task has no solution: there is nothing to compare."""


# --------------------------------------------------------------------------- plant
@dataclass(frozen=True)
class Mechanics:
    """The actuators of a task as one plant: block-diagonal A and S, B per load
    (column j feeds load j's node voltage), states and signals concatenated."""

    A: np.ndarray  # (n, n)
    B: np.ndarray  # (n, L)
    S: np.ndarray  # (m, n)
    x0: np.ndarray  # (n,)
    states: tuple  # slice of the state vector per load
    signal_names: tuple
    signal_units: tuple
    nodes: np.ndarray  # (L,) node index feeding each load
    Ts: float

    @property
    def order(self) -> int:
        return self.A.shape[0]


def mechanics(task: SwitchedTask) -> Mechanics:
    """The task's actuators (robust scenarios left out) as one plant. Signals keep their
    names for one actuator and become ``load.signal`` for more."""
    loads = task.actuators
    A = scipy.linalg.block_diag(*[ld.plant.A for ld in loads])
    S = scipy.linalg.block_diag(*[ld.plant.S for ld in loads])
    B = np.zeros((A.shape[0], len(loads)))
    states, names, units, at = [], [], [], 0
    for j, ld in enumerate(loads):
        n = ld.plant.A.shape[0]
        B[at:at + n, j] = ld.plant.B
        states.append(slice(at, at + n))
        at += n
        prefix = f"{ld.name}." if len(loads) > 1 else ""
        names += [prefix + s for s in ld.plant.signal_names]
        units += list(ld.plant.signal_units)
    x0 = np.concatenate([ld.x0 for ld in loads]).astype(float)
    return Mechanics(A, B, S, x0, tuple(states), tuple(names), tuple(units),
                     np.array([ld.node for ld in loads], int), task.Ts)


def final_rows(task: SwitchedTask) -> list[tuple[int, object]]:
    """(signal index in the combined plant, FinalRow) per final line, actuators in order."""
    out, at = [], 0
    for ld in task.actuators:
        out += [(at + row.signal, row) for row in ld.final]
        at += len(ld.plant.signal_names)
    return out


def circuit_run(task: SwitchedTask, modes: Sequence[int]) -> np.ndarray:
    """c(-1..N-1): the start state and the state after each mode (N+1 rows)."""
    c0 = task.c0.astype(float).reshape(1, task.n_nodes)
    return np.vstack([c0, task.run(modes)]) if len(modes) else c0


def plant_run(mech: Mechanics, c: np.ndarray, dist: Disturbance, noise: np.ndarray) -> np.ndarray:
    """Mechanical states x(0..N) under node voltages c(0..N-1) (rows), disturbed."""
    xs = np.empty((len(c) + 1, mech.order))
    xs[0] = mech.x0
    for k, ck in enumerate(c):
        xs[k + 1] = mech.A @ xs[k] + mech.B @ (ck[mech.nodes] + dist.offset_V) + noise[k]
    return xs


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Loop:
    """One controller applied to the disturbed plant."""

    name: str  # "open" or "closed"
    levels: np.ndarray  # (N,) applied mode (level) index per step
    input_V: np.ndarray  # (N,) the first actuator's commanded voltage (it sees input_V + offset)
    states: np.ndarray  # (N+1, n) disturbed plant
    signals: np.ndarray  # (N+1, m)
    final: dict  # signal name -> value at step N
    inside: dict  # final signal name -> inside its box
    energy_J: float  # recounted on the circuit maps (SwitchedTask.sequence_cost)
    charges: int
    switches: int

    @property
    def ok(self) -> bool:
        return all(self.inside.values())


@dataclass(frozen=True)
class StepSolve:
    """One re-optimisation at step k."""

    step: int
    status: str
    fallback: bool
    solve_s: float
    objective: Optional[float]
    level: int  # mode (level) applied at step k
    reason: str = ""


@dataclass(frozen=True)
class RecedingResult:
    """Both loops. ``node_names`` and the node voltages per loop are given for a circuit
    with a state (Case 2) only; a level circuit's node is the plant input."""

    task: str
    backend: str
    steps: int
    sample_s: float
    disturbance: Disturbance
    levels: tuple[str, ...]  # mode (level) names
    signal_names: tuple[str, ...]
    signal_units: tuple[str, ...]
    boxes: dict  # final signal name -> (lo, hi)
    open: Loop
    closed: Loop
    nominal_final: dict  # open-loop sequence on the undisturbed plant
    solves: tuple[StepSolve, ...]
    total_s: float
    notes: tuple[str, ...] = ()  # what the loop leaves out of the task as written
    resolved_on: str = "the compiled model"  # what each re-solve works on (text report)
    resolver: str = ""  # the same for the JSON ("" on a level circuit: not reported)
    node_names: tuple = ()
    open_nodes: Optional[np.ndarray] = None  # (N+1, n_c)
    closed_nodes: Optional[np.ndarray] = None
    objective: str = ""
    #: what the solver libraries warned about the re-solves: [{source, message, steps}]
    warnings: tuple = ()
    #: (Ac, Bc, S, {loop name: (N, actuators) plant inputs}) of the continuous model, from
    #: which the plot draws the motion between the samples; None without one (not in JSON)
    continuous: Optional[tuple] = field(default=None, repr=False, compare=False)

    @property
    def t(self) -> np.ndarray:
        """The sample times in seconds, t0 = 0 to tN (N+1 values, the loops' signal rows)."""
        return np.arange(self.steps + 1) * self.sample_s

    @property
    def fallbacks(self) -> list[int]:
        return [s.step for s in self.solves if s.fallback]

    @property
    def solve_times(self) -> list[float]:
        return [s.solve_s for s in self.solves]

    def to_pandas(self):
        """A DataFrame indexed by ``t_s`` (N+1 rows), per loop (``open_``, ``closed_``):
        the signals, the step that starts at t (``mode``, ``input_V``; empty at tN) and
        on a circuit with a state the node voltages. Needs pandas."""
        from pzc.util.views import pandas

        pd = pandas()
        columns = {}
        for lp in (self.open, self.closed):
            for i, name in enumerate(self.signal_names):
                columns[f"{lp.name}_{name}"] = lp.signals[:, i]
            columns[f"{lp.name}_mode"] = [self.levels[int(m)] for m in lp.levels] + [None]
            columns[f"{lp.name}_input_V"] = np.append(lp.input_V, np.nan)
            nodes = self.open_nodes if lp.name == "open" else self.closed_nodes
            for i, node in enumerate(self.node_names):
                columns[f"{lp.name}_{node}_V"] = nodes[:, i]
        return pd.DataFrame(columns, index=pd.Index(self.t, name="t_s"))

    def plot(self, ax=None, *, path: Optional[str] = None):
        """Both loops against time (thesis Figs 2.10-2.13) as a matplotlib Figure
        (``ax``: the caller's Axes, one per panel; ``path``: also saved)."""
        from pzc.analysis.receding.report import plot

        return plot(self, path, ax=ax)

    def __repr__(self) -> str:
        loops = ", ".join(f"{lp.name} loop {'inside' if lp.ok else 'MISSED'}" for lp in (self.open, self.closed))
        return (f"<pzc RecedingResult task {self.task!r}: {loops}; offset {self.disturbance.offset_V:+g} V, "
                f"{self.steps} steps, {len(self.fallbacks)} fallback(s)>")

    def _repr_html_(self) -> str:
        from pzc.report import format_si
        from pzc.util.views import html_table, mark

        mu = "\u00b5"
        d = self.disturbance
        noise = "" if d.noise_std is None else f", noise std {', '.join(f'{s:.3g}' for s in d.noise_std)}"
        rows = []
        for lp in (self.open, self.closed):
            finals = "; ".join(f"{name} {lp.final[name]:.6g} ({mark(lp.inside[name])})" for name in self.boxes)
            rows.append([f"{lp.name} loop", format_si(lp.energy_J, "J", mu), lp.charges, lp.switches,
                         finals, mark(lp.ok)])
        t = np.array(self.solve_times)
        caption = (f"receding horizon, task {self.task}: {self.steps} steps of "
                   f"{format_si(self.sample_s, 's', mu)}, offset {d.offset_V:+g} V{noise}; "
                   f"{len(t)} re-solves (mean {format_si(float(t.mean()), 's', mu)}), "
                   f"{len(self.fallbacks)} fallback(s)")
        return html_table(caption, rows, ["loop", "energy", "chargings", "switches",
                                          "final (inside the box)", "all inside"])

    def loop_notes(self, lp: Loop) -> list[str]:
        """The text report's extra line per loop on a circuit with a state: where the
        circuit ends."""
        if not self.node_names:
            return []
        c = (self.open_nodes if lp.name == "open" else self.closed_nodes)[-1]
        nodes = ", ".join(f"{n} = {v:.6g} V" for n, v in zip(self.node_names, c))
        kept = "" if lp.name == "open" else \
            f"; plan kept (tie) at {sum(s.status.endswith('plan kept') for s in self.solves)} step(s)"
        return [f"    circuit at the end: {nodes} ({self.objective}){kept}"]

    def to_dict(self) -> dict:
        def loop(lp: Loop) -> dict:
            return {"sequence": [self.levels[int(l)] for l in lp.levels],
                    "input_V": lp.input_V.tolist(), "states": lp.signals.tolist(),
                    "final": lp.final, "inside": lp.inside, "ok": lp.ok,
                    "energy_J": lp.energy_J, "charges": lp.charges, "switches": lp.switches}

        d = {"task": self.task, "backend": self.backend, "steps": self.steps,
             "sample_s": self.sample_s, "disturbance": self.disturbance.to_dict(),
             "signals": list(self.signal_names), "units": list(self.signal_units),
             "boxes": {k: list(v) for k, v in self.boxes.items()},
             "nominal_final": self.nominal_final,
             "open": loop(self.open), "closed": loop(self.closed),
             "solves": [{"step": s.step, "status": s.status, "fallback": s.fallback,
                         "solve_s": s.solve_s, "objective": s.objective,
                         "level": self.levels[s.level], "reason": s.reason}
                        for s in self.solves],
             "fallbacks": self.fallbacks, "total_s": self.total_s, "notes": list(self.notes),
             "warnings": [dict(w) for w in self.warnings]}
        if self.node_names:
            d["circuit"] = {"nodes": list(self.node_names), "objective": self.objective,
                            "open": self.open_nodes.tolist(), "closed": self.closed_nodes.tolist(),
                            "open_final": dict(zip(self.node_names, self.open_nodes[-1].tolist())),
                            "closed_final": dict(zip(self.node_names, self.closed_nodes[-1].tolist()))}
        if self.resolver:
            d["resolver"] = self.resolver
        return d


# --------------------------------------------------------------------------- solvers
def step_solver(compiled, backend: Optional[str] = None, options: SolveOptions = SolveOptions()):
    """The re-solver of a compiled task, chosen by the back end's capabilities (module
    docstring). ``backend`` None: the MILP on a level circuit (the compile's default),
    the exact DP on a circuit with a state (it proves each re-plan optimal, ~20x faster
    than the mode MILP on examples/receding_recovery.pzs)."""
    from pzc.analysis.receding.resolve_dp import RetargetSolver
    from pzc.analysis.receding.resolve_ir import RowShiftSolver

    finite = compiled.switched.is_finite_state
    name = backend or (ir_exact_backends() if finite else task_exact_backends())[0]
    caps = get_backend(name).capabilities
    if "exact" in caps and "task" in caps and not finite:
        return RetargetSolver(compiled, options)
    if "exact" in caps and "task" not in caps and finite:
        return RowShiftSolver(compiled, name, options)
    if finite:
        raise ValueError("receding horizon re-solves on a circuit with fixed levels shift the "
                         "rows of one compiled MILP: they need an exact back end that translates "
                         f"the IR ({', '.join(ir_exact_backends())}), not {name!r}")
    raise ValueError("receding horizon re-solves on a circuit with modes use the exact mode DP "
                     f"({', '.join(task_exact_backends())}), not {name!r}")


# --------------------------------------------------------------------------- loop
def _loop(name: str, task: SwitchedTask, mech: Mechanics, modes: np.ndarray,
          xs: np.ndarray, c: np.ndarray) -> Loop:
    sig = xs @ mech.S.T
    final = {mech.signal_names[i]: float(sig[-1, i]) for i in range(len(mech.signal_names))}
    inside = {}
    for idx, row in final_rows(task):
        slack = BOX_SLACK * row.tolerance
        inside[mech.signal_names[idx]] = bool(row.lo - slack <= sig[-1, idx] <= row.hi + slack)
    cost = task.sequence_cost(modes)
    u = c[1:, mech.nodes[0]]  # the first actuator's commanded voltage (without offset)
    return Loop(name, np.asarray(modes, int), u, xs, sig, final, inside,
                float(cost["energy_J"]), int(cost["charges"]), int(cost["switches"]))


def _objective_text(task: SwitchedTask) -> str:
    node = f" {task.node_names[task.objective_node]}" if task.objective == "final" else ""
    return f"{task.sense} {task.objective}{node}"


def run_receding(compiled, disturbance: Disturbance = Disturbance(), backend: Optional[str] = None,
                 options: SolveOptions = SolveOptions(), solver=None, on_step=None) -> RecedingResult:
    """Open loop vs shrinking-horizon closed loop on the disturbed plant.

    ``solver`` may be given to reuse one step solver across runs (:func:`step_solver`
    by default); ``on_step(k, N)`` is called after each re-solve (progress). Each re-solve
    runs with the solver libraries' output captured (:mod:`pzc.solvers.quiet`), the
    progress drawn between them; their warnings are the result's ``warnings``."""
    from pzc.solvers.quiet import by_step, solver_output_captured

    t_start = time.perf_counter()
    solver = solver or step_solver(compiled, backend, options)
    task = compiled.switched
    mech = mechanics(task)
    N = task.steps
    noise = disturbance.noise(N, mech.order)
    past: list[int] = []
    solves: list[StepSolve] = []
    warned: list[tuple[int, list]] = []
    c_prev, x_meas, plan, open_modes = task.c0.astype(float), mech.x0.copy(), None, None
    for k in range(N):
        with solver_output_captured() as found:
            modes, status, fb, obj, reason, dt = solver.solve(past, c_prev, x_meas, plan)
        warned.append((k, found))
        if k == 0:
            open_modes = modes.copy()
        plan, mk = modes, int(modes[k])
        solves.append(StepSolve(k, status, fb, dt, obj, mk, reason))
        past.append(mk)
        c_prev = task.modes[mk].apply(c_prev)
        x_meas = mech.A @ x_meas + mech.B @ (c_prev[mech.nodes] + disturbance.offset_V) + noise[k]
        if on_step is not None:
            on_step(k + 1, N)
    closed_modes = np.array(past, int)
    c_open, c_closed = circuit_run(task, open_modes), circuit_run(task, closed_modes)
    open_loop = _loop("open", task, mech, open_modes,
                      plant_run(mech, c_open[1:], disturbance, noise), c_open)
    closed = _loop("closed", task, mech, closed_modes,
                   plant_run(mech, c_closed[1:], disturbance, noise), c_closed)
    nominal = plant_run(mech, c_open[1:], Disturbance(), np.zeros((N, mech.order))) @ mech.S.T
    names = mech.signal_names
    circuit = {} if task.is_finite_state else dict(
        node_names=task.node_names, open_nodes=c_open, closed_nodes=c_closed,
        objective=_objective_text(task))
    return RecedingResult(
        task=task.name, backend=solver.backend, steps=N, sample_s=task.Ts,
        disturbance=disturbance, levels=task.mode_names, signal_names=names,
        signal_units=mech.signal_units,
        boxes={names[i]: (r.lo, r.hi) for i, r in final_rows(task)},
        open=open_loop, closed=closed,
        nominal_final={names[i]: float(nominal[-1, i]) for i in range(len(names))},
        solves=tuple(solves), total_s=time.perf_counter() - t_start, notes=task_notes(compiled),
        resolved_on=solver.resolved_on, resolver=solver.resolver, warnings=tuple(by_step(warned)),
        continuous=continuous_model(task, mech, {"open": c_open, "closed": c_closed}, disturbance),
        **circuit)


def continuous_model(task: SwitchedTask, mech: Mechanics, runs: dict, disturbance: Disturbance):
    """(Ac, Bc, S, {loop: plant inputs per step}) of the actuators as one continuous plant
    (eq 2.1; each input c(k+1) at the actuator's node plus the offset, held over step k as
    the sampled plant assumes, eq 2.2); None when an actuator has no continuous model."""
    loads = task.actuators
    if any(ld.plant.Ac is None for ld in loads):
        return None
    Ac = scipy.linalg.block_diag(*[np.asarray(ld.plant.Ac, float) for ld in loads])
    Bc = np.zeros((Ac.shape[0], len(loads)))
    for j, (ld, rows) in enumerate(zip(loads, mech.states)):
        Bc[rows, j] = np.asarray(ld.plant.Bc, float).reshape(-1)
    inputs = {name: c[1:, mech.nodes] + disturbance.offset_V for name, c in runs.items()}
    return Ac, Bc, mech.S, inputs


def task_notes(compiled) -> tuple[str, ...]:
    """Lines of the task that the closed loop does not carry out, said with the result:
    a ``robust`` line (thesis Fig 2.8) is a design over the parameter ranges, while the
    loop optimises and re-solves for the nominal parameters only."""
    if compiled.task.robust is None:
        return ()
    return ("the task has a `robust` line, but this simulates the nominal sequence: the open "
            "loop and every re-solve use the nominal parameters, not the robust sequence over "
            "the parameter ranges (that is `pzc compile`, docs/robust.md)",)

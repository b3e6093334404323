"""Closed loop by a shrinking receding horizon (thesis 2.5.3 and 3.3.5).

At step k the state x(k) of the disturbed plant is measured; the remaining N - k steps
are re-optimised from the current level, the first input of the new sequence is
applied, and so on to the end. The open-loop optimum applied to the same disturbed
plant is the comparison. The plant sees u(k) + d (a constant input offset in volts)
and x(k+1) = A x(k) + B (u(k) + d) + w(k), w(k) Gaussian with a given std per state.

Re-solves reuse the compiled IR (:func:`pzc.pipeline.build` once), never the text: the
lowering is linear, so for the condensed dynamics (eq 2.7) a measured state only shifts
the final rows by S·A^(N-k)·(x_meas(k) - x_pred(k)), where x_pred(k) is the nominal
state under the applied inputs, and the past is fixed through the bounds of the level
indicators z[j, l], j < k (their transition indicators and the charge limit follow).
:func:`step_model` makes that per-step IRModel from the nominal one; nothing else of the
model changes, so each re-solve is a bound change.

When a re-optimisation is infeasible the loop falls back to the minimum-final-error
sequence for the remaining steps: the same model with the box rows made elastic
(violation t_i >= 0 per final row, in tolerances t_i / tol_i), solved
lexicographically: first the violation of the first final line (the position the task
aims at), then that of the other lines, then the least energy.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Optional, Sequence

import numpy as np
import scipy.sparse as sp

from pzc.analysis.simulate import BOX_SLACK, sequence_cost
from pzc.solvers import SolveOptions, get_backend
from pzc.lower.passes.scaling import unscale_x
from pzc.ir import IRModel, VarKind
from pzc.task.from_levels import is_level_task

#: Back ends that translate the IR (the re-solves are bound changes on the IR).
IR_BACKENDS = ("highs", "pyomo", "cvxpy")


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


@dataclass(frozen=True)
class Loop:
    """One controller applied to the disturbed plant."""

    name: str  # "open" or "closed"
    levels: np.ndarray  # (N,) applied level index per step
    input_V: np.ndarray  # (N,) commanded voltage (the plant sees input_V + offset)
    states: np.ndarray  # (N+1, n) disturbed plant
    signals: np.ndarray  # (N+1, m)
    final: dict  # signal name -> value at step N
    inside: dict  # final signal name -> inside its box
    energy_J: float  # recounted on the automaton (sequence_cost)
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
    level: int  # level applied at step k
    reason: str = ""


@dataclass(frozen=True)
class RecedingResult:
    task: str
    backend: str
    steps: int
    sample_s: float
    disturbance: Disturbance
    levels: tuple[str, ...]
    signal_names: tuple[str, ...]
    signal_units: tuple[str, ...]
    boxes: dict  # final signal name -> (lo, hi)
    open: Loop
    closed: Loop
    nominal_final: dict  # open-loop sequence on the undisturbed plant
    solves: tuple[StepSolve, ...]
    total_s: float
    notes: tuple[str, ...] = ()  # what the loop leaves out of the task as written

    @property
    def fallbacks(self) -> list[int]:
        return [s.step for s in self.solves if s.fallback]

    @property
    def solve_times(self) -> list[float]:
        return [s.solve_s for s in self.solves]

    def to_dict(self) -> dict:
        def loop(lp: Loop) -> dict:
            return {"sequence": [self.levels[int(l)] for l in lp.levels],
                    "input_V": lp.input_V.tolist(), "states": lp.signals.tolist(),
                    "final": lp.final, "inside": lp.inside, "ok": lp.ok,
                    "energy_J": lp.energy_J, "charges": lp.charges, "switches": lp.switches}

        return {"task": self.task, "backend": self.backend, "steps": self.steps,
                "sample_s": self.sample_s, "disturbance": self.disturbance.to_dict(),
                "signals": list(self.signal_names), "units": list(self.signal_units),
                "boxes": {k: list(v) for k, v in self.boxes.items()},
                "nominal_final": self.nominal_final,
                "open": loop(self.open), "closed": loop(self.closed),
                "solves": [{"step": s.step, "status": s.status, "fallback": s.fallback,
                            "solve_s": s.solve_s, "objective": s.objective,
                            "level": self.levels[s.level], "reason": s.reason}
                           for s in self.solves],
                "fallbacks": self.fallbacks, "total_s": self.total_s, "notes": list(self.notes)}


# --------------------------------------------------------------------------- model
@dataclass(frozen=True)
class RecedingModel:
    """The nominal IR plus what a re-solve changes: the final rows (block ``final``),
    the level indicators, and the elastic fallback model built from the same IR."""

    lowered: object  # pzc.lower.passes.base.Lowered
    ir: IRModel
    final_rows: slice
    final_signals: np.ndarray  # signal index of each final row
    row_scale: np.ndarray  # scaling of the final rows (1 when unscaled)
    fallback_ir: IRModel
    fallback_rows: tuple[slice, slice]  # the elastic lower and upper rows
    violation: slice  # t block in the fallback model
    violation_weights: np.ndarray  # 1/tolerance per final row

    @property
    def task(self):
        return self.lowered.task


def receding_model(compiled) -> RecedingModel:
    """Prepare a compiled on-off task for re-solves (condensed dynamics only)."""
    if not is_level_task(compiled.switched) or compiled.lowered is None:
        raise ValueError("receding horizon works on circuits with fixed levels (on-off, Case 1)")
    if compiled.discrete.objective == "error" or not all(r.is_box for r in compiled.discrete.final):
        raise ValueError("receding horizon re-solves final boxes with a linear objective; "
                         "`minimize error` and target-only final lines are not supported")
    lowered = compiled.lowered
    if lowered.layout.get("dynamics") != "condensed":
        raise ValueError("receding horizon re-solves shift the final rows of the condensed "
                         "dynamics; build with LoweringOptions(dynamics='condensed')")
    ir, task = lowered.ir, lowered.task
    block = ir.row_block("final")
    rows = block.slice
    scale = ir.scaling.row_scale[rows] if ir.scaling is not None else np.ones(block.size)
    signals = np.array([r.signal for r in task.final], dtype=int)
    weights = np.array([1.0 / r.tolerance if r.tolerance > 0 else 1.0 for r in task.final])
    fb, lo_rows, hi_rows, t = _elastic(ir, rows, scale)
    return RecedingModel(lowered, ir, rows, signals, scale, fb, (lo_rows, hi_rows), t, weights)


def _elastic(ir: IRModel, rows: slice, scale: np.ndarray):
    """The IR with its final rows replaced by lo <= F x + t and F x - t <= hi, t >= 0
    (t in physical signal units; the scaled row i carries t_i / row_scale_i)."""
    m = rows.stop - rows.start
    lo, hi = ir.row_lo.copy(), ir.row_hi.copy()
    F = ir.A[rows]
    lo[rows], hi[rows] = -np.inf, np.inf  # the hard box rows are switched off
    base = replace(ir, row_lo=lo, row_hi=hi, scaling=ir.scaling)
    fb, t = base.add_vars("violation", (m,), VarKind.CONTINUOUS, 0.0, np.inf, "receding-fallback",
                          note="distance of final signal i outside its box")
    F = sp.csr_matrix((F.data, F.indices, F.indptr), shape=(m, fb.n_vars))
    T = sp.csr_matrix((np.ones(m) / scale, (np.arange(m), t.start + np.arange(m))), shape=(m, fb.n_vars))
    fb, lo_b = fb.add_rows("final_elastic_lo", F + T, ir.row_lo[rows], np.inf, "receding-fallback",
                           note="F x + t >= lo")
    fb, hi_b = fb.add_rows("final_elastic_hi", F - T, -np.inf, ir.row_hi[rows], "receding-fallback",
                           note="F x - t <= hi")
    if fb.scaling is not None:  # the new columns and rows are unscaled
        s = fb.scaling
        fb = replace(fb, scaling=replace(s, col_scale=np.concatenate([s.col_scale, np.ones(m)]),
                                         row_scale=np.concatenate([s.row_scale, scale, scale])))
    return fb.mark_pass("receding-fallback"), lo_b.slice, hi_b.slice, t.slice


def step_model(rm: RecedingModel, past: Sequence[int], shift: np.ndarray,
               fallback: bool = False) -> IRModel:
    """The IR for a re-solve at step k = len(past): z[j] fixed to the applied levels
    for j < k, final rows shifted by ``shift`` (per final row, physical units: the
    measured minus the predicted contribution of x(k) to the final signals)."""
    ir = rm.fallback_ir if fallback else rm.ir
    z = rm.lowered.layout["levels"]
    L = z.shape[1]
    lb, ub = ir.lb.copy(), ir.ub.copy()
    col = ir.scaling.col_scale if ir.scaling is not None else np.ones(ir.n_vars)
    for j, l in enumerate(past):
        cols = z.start + j * L + np.arange(L)
        one = (np.arange(L) == int(l)).astype(float)
        if ub[cols[int(l)]] * col[cols[int(l)]] < 0.5:
            raise ValueError(f"level {l} at step {j} is not allowed by the model")
        lb[cols] = ub[cols] = one / col[cols]
    lo, hi = ir.row_lo.copy(), ir.row_hi.copy()
    d = np.asarray(shift, float) / rm.row_scale
    blocks = rm.fallback_rows if fallback else (rm.final_rows, rm.final_rows)
    lo[blocks[0]] -= d
    hi[blocks[1]] -= d
    return replace(ir.with_bounds(lb, ub), row_lo=lo, row_hi=hi)


def _levels_of(rm: RecedingModel, ir: IRModel, x: np.ndarray) -> np.ndarray:
    z = rm.lowered.layout["levels"]
    xu = unscale_x(ir.scaling, x)
    return np.argmax(xu[z.slice].reshape(z.shape), axis=1)


# --------------------------------------------------------------------------- solves
class StepSolver:
    """Re-solves of one compiled task: :meth:`solve` returns the full level sequence
    (past steps as given) optimal from the measured state, or the fallback."""

    def __init__(self, compiled, backend: str = "highs", options: SolveOptions = SolveOptions()):
        if backend not in IR_BACKENDS:
            raise ValueError(f"receding horizon re-solves need a back end that solves the IR "
                             f"({', '.join(IR_BACKENDS)}), not {backend!r}")
        self.rm = receding_model(compiled)
        self.backend, self.be, self.options = backend, get_backend(backend), options

    def solve(self, past: Sequence[int], shift: np.ndarray, x_meas: Optional[np.ndarray] = None):
        """(levels, status, fallback, objective, reason, solve_s) at step len(past);
        ``x_meas`` is unused here (its effect is ``shift``), the text solver needs it."""
        rm, t0 = self.rm, time.perf_counter()
        ir = step_model(rm, past, shift)
        sol = self.be.solve(ir, rm.task, self.options)
        if sol.status.has_solution and sol.x is not None:
            obj = None if sol.objective is None else sol.objective * (ir.scaling.obj_scale if ir.scaling else 1)
            return (_levels_of(rm, ir, sol.x), sol.status.value, False, obj, "",
                    time.perf_counter() - t0)
        reason = sol.message or f"re-optimisation {sol.status.value}"
        levels, _ = self.fallback(past, shift)
        return levels, "fallback", True, None, reason, time.perf_counter() - t0

    def fallback(self, past: Sequence[int], shift: np.ndarray):
        """Lexicographic minimum final error: first the violation of the first final
        line (t_0 / tol_0, the position), then the summed violation of the others
        (t_i / tol_i), then the energy; each stage caps the one before. Returns the
        levels and the violations (physical units) per final row."""
        rm = self.rm
        ir = step_model(rm, past, shift, fallback=True)
        m = rm.violation.stop - rm.violation.start
        stages = []
        for rows in ([0], list(range(1, m))):
            if rows:
                c = np.zeros(ir.n_vars)
                c[rm.violation.start + np.array(rows)] = rm.violation_weights[rows]
                stages.append(c)
        stages.append(ir.c.copy())
        model, x = ir, None
        for i, c in enumerate(stages):
            sol = self.be.solve(replace(model, c=c, c0=0.0 if i < len(stages) - 1 else ir.c0),
                                rm.task, self.options)
            if not (sol.status.has_solution and sol.x is not None):
                if x is None:
                    raise RuntimeError(f"the minimum-error fallback failed: {sol.status.value} "
                                       f"{sol.message}".rstrip())
                break  # keep the previous stage's answer
            x = sol.x
            if i < len(stages) - 1:  # cap this stage's value for the next ones
                best = float(c @ x)
                model, _ = model.add_rows(f"violation_cap{i}", sp.csr_matrix(c.reshape(1, -1)),
                                          -np.inf, best * (1 + 1e-7) + 1e-9, "receding-fallback")
                if model.scaling is not None:
                    sc = model.scaling
                    model = replace(model, scaling=replace(
                        sc, row_scale=np.concatenate([sc.row_scale, [1.0]])))
        return _levels_of(rm, ir, x), unscale_x(ir.scaling, x)[rm.violation]


# --------------------------------------------------------------------------- loop
def plant_run(task, levels: Sequence[int], dist: Disturbance, noise: np.ndarray) -> np.ndarray:
    """States x(0..N) of the disturbed plant under a level sequence."""
    A, B = task.plant.A, task.plant.B
    u = task.voltages[np.asarray(levels, dtype=int)]
    xs = np.empty((len(u) + 1, A.shape[0]))
    xs[0] = task.x0
    for k, uk in enumerate(u):
        xs[k + 1] = A @ xs[k] + B * (uk + dist.offset_V) + noise[k]
    return xs


def _loop(name: str, task, levels: np.ndarray, xs: np.ndarray) -> Loop:
    S, names = task.plant.S, task.plant.signal_names
    sig = xs @ S.T
    final = {names[i]: float(sig[-1, i]) for i in range(len(names))}
    inside = {}
    for row in task.final:
        slack = BOX_SLACK * row.tolerance
        inside[names[row.signal]] = bool(row.lo - slack <= sig[-1, row.signal] <= row.hi + slack)
    cost = sequence_cost(task, levels)
    return Loop(name, np.asarray(levels, int), task.voltages[np.asarray(levels, int)], xs, sig,
                final, inside, float(cost.energy_J), int(cost.charges), int(cost.switches))


def run_receding(compiled, disturbance: Disturbance = Disturbance(), backend: str = "highs",
                 options: SolveOptions = SolveOptions(), solver: Optional[StepSolver] = None,
                 on_step=None) -> RecedingResult:
    """Open loop vs shrinking-horizon closed loop on the disturbed plant.

    ``solver`` may be given to reuse one :class:`StepSolver` across runs;
    ``on_step(k, N)`` is called after each re-solve (progress)."""
    t_start = time.perf_counter()
    solver = solver or StepSolver(compiled, backend, options)
    task = solver.rm.task
    A, B, S = task.plant.A, task.plant.B, task.plant.S
    N, n = task.steps, task.plant.order
    idx = solver.rm.final_signals
    noise = disturbance.noise(N, n)
    powers = [np.linalg.matrix_power(A, N - k) for k in range(N + 1)]

    past: list[int] = []
    solves: list[StepSolve] = []
    x_meas = task.x0.astype(float).copy()
    x_pred = task.x0.astype(float).copy()
    open_levels = None
    for k in range(N):
        shift = (S @ powers[k] @ (x_meas - x_pred))[idx]
        levels, status, fb, obj, reason, dt = solver.solve(past, shift, x_meas)
        if k == 0:
            if fb:
                raise RecedingInfeasible(reason or "the nominal task is infeasible")
            open_levels = levels.copy()
        lk = int(levels[k])
        solves.append(StepSolve(k, status, fb, dt, obj, lk, reason))
        past.append(lk)
        u = task.voltages[lk]
        x_pred = A @ x_pred + B * u
        x_meas = A @ x_meas + B * (u + disturbance.offset_V) + noise[k]
        if on_step is not None:
            on_step(k + 1, N)
    closed_levels = np.array(past, dtype=int)
    open_loop = _loop("open", task, open_levels, plant_run(task, open_levels, disturbance, noise))
    closed = _loop("closed", task, closed_levels, plant_run(task, closed_levels, disturbance, noise))
    nominal = plant_run(task, open_levels, Disturbance(), np.zeros((N, n))) @ S.T
    names = task.plant.signal_names
    return RecedingResult(
        task=task.name, backend=solver.backend, steps=N, sample_s=task.plant.Ts,
        disturbance=disturbance, levels=task.levels, signal_names=names,
        signal_units=task.plant.signal_units,
        boxes={names[r.signal]: (r.lo, r.hi) for r in task.final},
        open=open_loop, closed=closed,
        nominal_final={names[i]: float(nominal[-1, i]) for i in range(len(names))},
        solves=tuple(solves), total_s=time.perf_counter() - t_start, notes=task_notes(compiled))


def task_notes(compiled) -> tuple[str, ...]:
    """Lines of the task that the closed loop does not carry out, said with the result:
    a ``robust`` line (thesis Fig 2.8) is a design over the parameter ranges, while the
    loop optimises and re-solves for the nominal parameters only."""
    if compiled.task.robust is None:
        return ()
    return ("the task has a `robust` line, but this simulates the nominal sequence: the open "
            "loop and every re-solve use the nominal parameters, not the robust sequence over "
            "the parameter ranges (that is `pzc compile`, docs/robust.md)",)


class RecedingInfeasible(RuntimeError):
    """The nominal (open-loop) task has no solution: there is nothing to compare."""

"""The exactness check: the compiled C law against the exact solver over the box.

The generated pzc_law.c is built with the host gcc as a shared library and loaded with
ctypes. At >= 10,000 random points of the law's tube (spread over the decision steps and
each step's boxes) plus every corner of every box at every step, its decision is
compared with the exact optimum of the remaining-horizon task there: the cheapest of
every sequence that can meet the final box from some state of the step's boxes of the
law's tube (steps 1-2 of
:mod:`pzc.codegen.law`, in double, without dominance, reduction or rounding margin),
which a few points also cross-check against the ``enumerate`` back end of the pipeline
(the meet-in-the-middle search, solved from scratch). The C law's plan is re-simulated
from the point in double precision in physical units (:meth:`SwitchedTask.final_signals`
of the remaining-horizon task): its final box, by the exact solvers' acceptance rule,
and its cost.

On a circuit with a continuous node state (:func:`check_affine`) the points cover the
node voltages too, the reference is every candidate of the exact Case-2 generation
(:mod:`pzc.codegen.law_affine`), and the cross-check solves with the exact circuit
dynamic program (pzc.solvers.dp_circuit, through the same ``enumerate`` back end).

A q15 law is checked at the int16 states it can be given (each point moved to the
nearest grid state inside its tube box, :func:`pzc.codegen.q15.on_grid`): its exactness
is at the state it reads; the rounding of a physical state to int16 is the caller's
measurement, whose effect on the final rows the certificate bounds (``q15``).

Counted: ``exact_share`` (points where the law's plan costs what the optimum costs,
ties allowed: within 1e-9 of max(|optimum|, the objective's unit), :meth:`Tally.ties`; points without a feasible sequence count when the law says so),
``worst_energy_gap`` (relative, over the points where both exist and the optimum is
positive; a miss where a feasible sequence exists counts as an infinite gap),
``final_box_met_share`` (over the points where a feasible sequence exists: the law's
plan meets the box) and ``infeasible_points``.
"""
from __future__ import annotations

import ctypes
import math
import subprocess
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Optional

import numpy as np

from pzc.codegen.charges import ChargeCount
from pzc.codegen.emit_c import q15_state_scale, with_entry_scales
from pzc.codegen.family import StateBox, at_state
from pzc.codegen.law import Law, first_feasible, reference_tables
from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError
from pzc.solvers.exact import final_tolerance
from pzc.task.switched import SwitchedTask

MIN_POINTS = 10_000
CROSS_CHECKS = 6
CTYPE = {"double": ctypes.c_double, "float32": ctypes.c_float, "q15": ctypes.c_int16}


@dataclass(frozen=True)
class Exactness:
    points: int
    exact_share: float
    exact_share_feasible: float
    worst_energy_gap: float
    final_box_met_share: float
    infeasible_points: int
    cross_checked: int
    cross_agreed: int
    #: the verification points (steps[i], states[i]) in the order checked, and which of
    #: them are box corners: the toolchain step (pzc.codegen.certificate) emulates the
    #: compiled law on them
    steps: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False, compare=False)
    states: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False, compare=False)
    corner: np.ndarray = field(default_factory=lambda: np.zeros(0, bool), repr=False, compare=False)

    def to_json(self) -> dict:
        gap = self.worst_energy_gap
        return {"points": self.points, "exact_share": self.exact_share,
                "exact_share_feasible": self.exact_share_feasible,
                "worst_energy_gap": gap if math.isfinite(gap) else None,
                "final_box_met_share": self.final_box_met_share,
                "infeasible_points": self.infeasible_points,
                "cross_checked_with_enumerate": {"points": self.cross_checked, "agreed": self.cross_agreed}}


@dataclass(frozen=True)
class Replay:
    """What re-simulating a plan from a point shares with every point of the same step,
    previous mode, circuit state and plan (:class:`Tally`): the remaining-horizon task
    built at the first of them, the plan's legality (within the charges left under a
    limit), its objective unless it is ``minimize error`` (which reads the plant state),
    and per actuator the inputs' part of the final signals (Phi c, eq 2.7)."""

    sub: SwitchedTask
    legal: bool
    cost: Optional[float]
    forced: tuple

    @classmethod
    def of(cls, sub: SwitchedTask, plan: np.ndarray) -> "Replay":
        c = sub.run(plan) if len(plan) else None
        forced = tuple(sub.input_map(ld) @ c[:, ld.node] if c is not None else 0.0
                       for ld in sub.actuators)
        cost = None if sub.objective == "error" else sub.objective_value(plan)
        within = sub.charge_limit is None or sub.sequence_cost(plan)["charges"] <= sub.charge_limit
        return cls(sub, sub.legal(plan) and within, cost, forced)

    def final_signals(self, x0s) -> np.ndarray:
        """The actuators' final-line signals from plant states ``x0s`` (one per actuator),
        as :meth:`SwitchedTask.final_signals` computes them: the free response plus the
        inputs' part."""
        out = []
        for ld, x0, forced in zip(self.sub.actuators, x0s, self.forced):
            s = self.sub.free_response(replace(ld, x0=x0)) + forced
            out += [s[row.signal] for row in ld.final]
        return np.array(out, float)


def actuator_states(task: SwitchedTask, x: np.ndarray) -> list[np.ndarray]:
    """Each actuator's part of the law's state x (the loads' states in load order, as
    :func:`pzc.codegen.family.at_state` splits it)."""
    out, at = [], 0
    for ld in task.loads:
        if not ld.scenario:
            out.append(np.asarray(x[at:at + ld.plant.order], float).copy())
        at += ld.plant.order
    return out


def objective_unit(task: SwitchedTask) -> float:
    """The natural size of the task's objective, the floor of :meth:`Tally.ties`: for
    supply energy one charging of every circuit node from 0 to the supply (C Vs^2, eqs
    3.12-3.13), for mode changes one switch; 0 (purely relative) otherwise."""
    if task.objective == "energy":
        return float(np.sum(task.capacitances)) * task.supply ** 2
    return 1.0 if task.objective == "switches" else 0.0


class Tally:
    """The counts of the module docstring, one point at a time, for both law kinds: the
    C law's decision ``a``/``plan`` against the optimum ``opt`` (inf: no feasible
    sequence from the point), the plan re-simulated from the point in double precision
    on the remaining-horizon task (its final box by the exact solvers' acceptance rule,
    its legality and its cost). What does not depend on the plant state is computed
    once per (step, previous mode, circuit state, plan) (:class:`Replay`): the same
    operations on the same numbers, so the same counts, at a fraction of the time."""

    #: a plan is exact when it costs at most the optimum plus this share of it, or of the
    #: objective's unit near zero (ties, :meth:`ties`)
    TIE = 1e-9

    def __init__(self, task: SwitchedTask):
        final = task.actuators[0].final
        self.task = task
        self.rows = [i for i, r in enumerate(final) if r.is_box]
        self.lo = np.array([final[i].lo for i in self.rows])
        self.hi = np.array([final[i].hi for i in self.rows])
        self.exact = self.exact_feasible = self.feasible = self.infeasible = self.met = 0
        self.worst = 0.0
        self._replays: dict[tuple, Replay] = {}
        self.unit = objective_unit(task)

    def ties(self, cost: float, opt: float) -> bool:
        """A plan costing ``cost`` is exact against the optimum ``opt``: within TIE of
        it, relative to the larger of |opt| and the objective's unit (so an optimum that
        is float noise around zero, e.g. -5e-23 J, ties with a plan costing 0)."""
        return cost <= opt + self.TIE * max(abs(opt), self.unit)

    def add(self, a: int, plan: np.ndarray, opt: float, x: np.ndarray, where: tuple, sub) -> None:
        """One point x; ``where`` (hashable) tells its remaining-horizon task apart from
        the plant state (the step, the previous mode and, on a circuit with a continuous
        state, the node voltages), ``sub()`` builds that task (only when needed)."""
        if not math.isfinite(opt):
            self.infeasible += 1
            self.exact += int(a < 0)
            return
        self.feasible += 1
        if a < 0:
            self.worst = math.inf
            return
        key = (where, np.asarray(plan).tobytes())
        replay = self._replays.get(key)
        if replay is None:
            replay = self._replays[key] = Replay.of(sub(), plan)
        signals = replay.final_signals(actuator_states(self.task, x))
        s = signals[self.rows]
        tol = final_tolerance(self.lo, self.hi, np.abs(s) + 1.0)
        ok = bool(np.all((s >= self.lo - tol) & (s <= self.hi + tol))) and replay.legal
        self.met += int(ok)
        cost = float(replay.sub.final_error(signals)) if replay.cost is None else replay.cost
        if not ok:
            self.worst = math.inf
        elif self.ties(cost, opt):
            self.exact += 1
            self.exact_feasible += 1
        else:
            self.worst = max(self.worst, (cost - opt) / opt) if opt > 0 else math.inf

    def result(self, pts, corner, checked: int, agreed: int) -> Exactness:
        n, f = len(pts), self.feasible
        return Exactness(n, self.exact / n, self.exact_feasible / f if f else 1.0, self.worst,
                         self.met / f if f else 1.0, self.infeasible, checked, agreed,
                         *_verification(pts, corner))


class ToolchainMissing(PzcError):
    """The host C compiler the exactness check needs is not installed."""


def find_gcc() -> str:
    """The host compiler the check builds with: :func:`pzc.codegen.toolchain.host_compiler`
    ($CC if set, else gcc, else cc), the same as the measurement's and `simulate --law`'s."""
    from pzc.codegen import toolchain

    try:
        return toolchain.host_compiler()
    except toolchain.ToolchainMissing:
        raise ToolchainMissing(Diagnostic(Code.UNAVAILABLE, "no host C compiler (gcc, or $CC) on PATH: the exactness "
                                          "check builds the generated law", expected="gcc on PATH",
                                          help="install gcc (Debian: `apt-get install gcc`)")) from None


def build_shared(src_dir: Path, out: Path) -> Path:
    """Compile pzc_law.c (C99, warnings as errors) into a shared library; main.c too, as a
    check that the example builds."""
    gcc = find_gcc()
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror"]
    builds = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
              for cmd in ([gcc, *flags, "-shared", "-fPIC", str(src_dir / "pzc_law.c"), "-o", str(out)],
                          [gcc, *flags, str(src_dir / "main.c"), str(src_dir / "pzc_law.c"),
                           "-o", str(out.with_suffix(".main"))])]  # the two at once
    for res in builds:
        _, err = res.communicate()
        if res.returncode != 0:
            for other in builds:
                other.communicate()
            raise PzcError(Diagnostic(Code.UNAVAILABLE, "the generated C does not build with "
                                      f"{gcc}: {err.strip()[:400]}", expected="C99 that gcc accepts"))
    return out


class CLaw:
    """The compiled law, called through ctypes."""

    def __init__(self, lib: Path, law: Law, fmt: str):
        self.lib = ctypes.CDLL(str(lib))
        self.fn = self.lib.pzc_law_decide
        self.fn.restype = ctypes.c_int
        self.real = CTYPE[fmt]
        self.fmt, self.law = fmt, law
        self.scale = with_entry_scales(law, q15_state_scale(law.box.lo, law.box.hi))

    def encode(self, x: np.ndarray):
        if self.fmt == "q15":
            q = np.clip(np.round(x / self.scale * 32768), -32768, 32767).astype(int)
            return (self.real * len(x))(*q.tolist())
        return (self.real * len(x))(*x.tolist())

    def decide(self, k: int, x: np.ndarray) -> tuple[int, np.ndarray]:
        plan = (ctypes.c_int8 * self.law.steps)()
        a = self.fn(ctypes.c_int(k), self.encode(x), plan)
        return int(a), np.array(plan[: self.law.steps - k], int)


def corners_at(box: StateBox, law: Law) -> int:
    """How many corner points :func:`sample_points` puts first."""
    return law.verification_points(0, np.random.default_rng(0))[1]


def sample_points(box: StateBox, law: Law, total: int, rng) -> list[tuple[int, np.ndarray]]:
    """(k, x) pairs: every corner of every box of the law's tube at every step (the first
    ``corners_at(box, law)`` of them), then random points, ``total`` at least in all
    (:meth:`pzc.codegen.law.Law.verification_points`)."""
    return law.verification_points(total, rng)[0]


def check(task: SwitchedTask, law: Law, lib: Path, fmt: str, points: int = MIN_POINTS,
          seed: int = 1, progress=None) -> Exactness:
    """Run the comparison of the module docstring."""
    rng = np.random.default_rng(seed)
    box = law.box
    claw = CLaw(lib, law, fmt)
    pts = sample_points(box, law, points, rng)
    corner = np.arange(len(pts)) < corners_at(box, law)
    if fmt == "q15":  # the int16 states the law can be given (pzc.codegen.q15)
        from pzc.codegen.q15 import on_grid

        pts, kept = on_grid(law, pts, claw.scale)
        corner = corner[kept]
    if progress:
        progress(0, len(pts))
    ks = sorted({k for k, _ in pts})
    ref, maps = reference_tables(task, law.tube, ks, law.kind)
    prev = [law.prev_mode(x) for _, x in pts]
    keys = [(k, p, _left(law, x)) for (k, x), p in zip(pts, prev)]
    tables = {key: allowed_at(ref[key[:2]], law, x) for key, (_, x) in zip(keys, pts)}
    optimum = _first_feasible_per_point(tables, keys, [maps[k] @ x[:box.size] for k, x in pts])
    tally = Tally(task)
    for n, ((k, x), p, key, best) in enumerate(zip(pts, prev, keys, optimum)):
        table = tables[key]
        a, plan = claw.decide(k, x)
        tally.add(a, plan, float(table.cost[best]) if best >= 0 else math.inf, x, key,
                  lambda: at_state(task, box, x, k, p))
        if progress and n % 500 == 0:
            progress(n, len(pts))
    agreed, checked = _cross_check(task, law, ref, maps, pts, rng)
    if progress:
        progress(len(pts), len(pts))
    return tally.result(pts, corner, checked, agreed)


def _left(law: Law, x: np.ndarray):
    """The charges left that x says (None without a charge limit)."""
    return law.charges.read(x, law.box.size)[0] if law.charges and law.charges.names else None


def allowed_at(table, law: Law, x: np.ndarray):
    """The reference candidates the charges left of x allow (all without a limit)."""
    left = _left(law, x)
    return table if left is None else table.within(left)


def _first_feasible_per_point(tables: dict, keys: list, zs: list) -> list[int]:
    """:func:`pzc.codegen.law.first_feasible` of each point's reference table (``tables``
    by the point's key: step, previous level, charges left) at its z, one call per table."""
    out = [-1] * len(keys)
    groups: dict[tuple, list[int]] = {}
    for i, key in enumerate(keys):
        groups.setdefault(key, []).append(i)
    for key, idx in groups.items():
        for i, best in zip(idx, first_feasible(tables[key], np.array([zs[i] for i in idx]))):
            out[i] = int(best)
    return out


def _verification(pts, corner) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(steps, states, corner) arrays of the checked points."""
    return (np.array([k for k, _ in pts], int), np.array([x for _, x in pts], float),
            np.asarray(corner, bool))


def _cross_check(task, law, ref, maps, pts, rng) -> tuple[int, int]:
    """Solve a few points from scratch with the enumerate back end (meet in the middle) and
    compare its optimum (or its proof of infeasibility) with the reference's."""
    from pzc.ir import Status
    from pzc.solvers.base import SolveOptions
    from pzc.solvers.enumerate import EnumerateBackend

    backend = EnumerateBackend()
    box = law.box
    picks = rng.choice(len(pts), min(CROSS_CHECKS, len(pts)), replace=False)
    agreed = 0
    for i in picks:
        k, x = pts[int(i)]
        p = int(np.argmin(np.abs(np.array([m.b[0] for m in task.modes]) - x[box.plant])))
        table = allowed_at(ref[(k, p)], law, x)
        best = first_feasible(table, (maps[k] @ x[:box.size])[None, :])[0]
        sol = backend.solve(None, at_state(task, box, x, k, p), SolveOptions())
        if best < 0:
            agreed += int(sol.status is Status.INFEASIBLE)
        else:
            opt = float(table.cost[best])
            agreed += int(sol.status is Status.OPTIMAL
                          and abs(sol.objective - opt) <= 1e-9 * max(abs(opt), objective_unit(task)))
    return agreed, len(picks)


def check_affine(task: SwitchedTask, law, lib: Path, fmt: str, points: int = MIN_POINTS,
                 seed: int = 1, progress=None, cross_checks: int = CROSS_CHECKS) -> Exactness:
    """The comparison of the module docstring for a Case-2 law
    (:mod:`pzc.codegen.law_affine`): points drawn over the whole box (plant states and node
    voltages) at every step, plus every corner of the box at every step; the reference is
    every candidate of the exact generation, its optimum the cheapest feasible one. Under
    a charge limit each point carries charges left and closed (corners at both ends of
    each) and is compared with the task from the previous step that closed says."""
    from pzc.codegen import law_affine

    rng = np.random.default_rng(seed)
    box = law.box
    claw = CLaw(lib, law, fmt)
    ks = sorted(law.tables)
    per = math.ceil(max(points - len(ks) * 2 ** box.size, 0) / len(ks))
    corners = box.corners()
    count = law.charges or ChargeCount.none()
    pts, corner = [], []
    for k in ks:
        xs, n_corners = count.extend(np.vstack([corners, box.sample(per, rng)]), len(corners), rng)
        pts += [(k, x) for x in xs]
        corner.append(np.arange(len(xs)) < n_corners)
    corner = np.concatenate(corner)
    if progress:
        progress(0, len(pts))
    ref, maps = law_affine.law_reference(task, law, ks)
    best = {}
    for k in ks:
        xs = np.array([x for kk, x in pts if kk == k])
        best[k] = iter(zip(*law_affine.best_at(ref[k], maps[k], box, xs, count=count)))
    initial = task.mode_index(task.initial_mode)
    prevs = [initial if not count.names else count.prev_closed if count.read(x, box.size)[1] else count.prev_open
             for _, x in pts]
    tally = Tally(task)
    optimum = []
    for n, (k, x) in enumerate(pts):
        i, opt = next(best[k])
        optimum.append(opt if i >= 0 else math.inf)
        a, plan = claw.decide(k, x)
        tally.add(a, plan, optimum[-1], x, (k, np.asarray(x[box.plant:], float).tobytes()),
                  lambda: at_state(task, box, x, k, prevs[n]))
        if progress and n % 500 == 0:
            progress(n, len(pts))
    agreed, checked = _cross_check_affine(task, box, pts, optimum, prevs, rng, cross_checks)
    if progress:
        progress(len(pts), len(pts))
    return tally.result(pts, corner, checked, agreed)


def _cross_check_affine(task, box, pts, optimum, prevs, rng, count) -> tuple[int, int]:
    """Solve ``count`` points from scratch with the enumerate back end (the exact circuit
    dynamic program of pzc.solvers.dp_circuit) and compare its optimum or its proof of
    infeasibility with the reference's."""
    from pzc.ir import Status
    from pzc.solvers.base import SolveOptions
    from pzc.solvers.enumerate import EnumerateBackend

    backend = EnumerateBackend()
    feasible = [i for i, c in enumerate(optimum) if math.isfinite(c)]
    others = [i for i, c in enumerate(optimum) if not math.isfinite(c)]
    half = min(len(feasible), count - count // 3)
    picks = list(rng.choice(feasible, half, replace=False)) if half else []
    if others and count - half:
        picks += list(rng.choice(others, min(len(others), count - half), replace=False))
    agreed = 0
    for i in picks:
        k, x = pts[int(i)]
        sol = backend.solve(None, at_state(task, box, x, k, prevs[int(i)]), SolveOptions())
        opt = optimum[int(i)]
        if not math.isfinite(opt):
            agreed += int(sol.status is Status.INFEASIBLE)
        else:
            agreed += int(sol.status is Status.OPTIMAL
                          and abs(sol.objective - opt) <= 1e-7 * max(abs(opt), objective_unit(task), 1e-300))
    return agreed, len(picks)

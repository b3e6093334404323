"""The on-board law of a task that minimises the final error (``minimize error``).

Why the law is a nearest-neighbour query (thesis eq 2.9 with weights, eqs 2.7 and 3.1).
On a circuit with fixed levels the final signals of a remaining sequence sigma from
decision step k are s(N) = z + c_sigma, z = M_k x = S A^(N-k) x the free final response
(affine in the state x) and c_sigma = Phi V_sigma the sequence's contribution, which does
not depend on x. The objective is

    e_sigma(z) = sum_r w_r (z_r + c_sigma,r - t_r)^2 = sum_r w_r (z_r + d_sigma,r)^2,

d_sigma = c_sigma - t, so the optimum at x is the legal sequence whose stored point -d
is nearest to z in the weighted norm, among those meeting the final box (the lines with
a tolerance: lower <= z <= upper row by row, as in :mod:`pzc.codegen.law`). The law
stores, per decision step k and previous level p, only the sequences that can be that
nearest point somewhere in the boxes of z the step serves, found exactly:

1. Bound. U, an upper bound on the optimum over a z-box b: on a grid of cells of b, the
   least over a few near sequences meeting the final box on all of b of their largest
   error over the cell (a convex quadratic: largest at a corner). Every optimum in b
   costs at most U. Where the final box is met on part of b only, there is no such
   bound (U = inf) and step 2 generates every sequence meeting the final box.
2. Generation. A sequence optimal somewhere in b has e(z) <= U there, so each weighted
   row has |z_r + d_r| <= sqrt(U / w_r): a box of half-width sqrt(U / w_r) around the
   target, intersected with the line's own box. The backward generation of
   :func:`pzc.codegen.law.generate_tails` (its interval prune) keeps every sequence that
   can end in that box from some state of b. It starts from a small U, and when the bound
   of its own survivors exceeds the U it was generated with, it runs again with that
   bound (which the larger set can only lower), up to the U that prunes nothing. Its
   merging keeps one of the tails whose offsets agree to a millionth of the window's
   width (the energy laws' rule): exact for equal offsets; for merely close ones the
   error of the kept one exceeds the other's by at most about 4e-6 U per final line
   (the brute-force check finds the gap 0 on the examples).
3. Screen, exact. Of those, the sequences legal after p, meeting the final box somewhere
   in b, with least error over b (per row, z clipped to b) at most U.
4. Cell test, exact. A sequence nearest at a grid point is kept; any other one is kept
   when its weighted Voronoi cell meets b: one LP (HiGHS) over z in b and its final box,
   e_i(z) <= e_j(z) (linear in z) against its ``COMPETITORS`` nearest screened rivals
   that meet the final box wherever it does (where it is the optimum they are feasible,
   so it is no worse than each). Fewer rivals only enlarge the cell, so a dropped
   sequence is never the optimum (the LP's right-hand sides get a small slack for the
   same reason).

Ties (equal error) go to the first in the table's order (the plans in lexicographic
order). The C finds the optimum in a few steps (:func:`with_buckets`, :class:`Buckets`):
each table's z-box is cut into a grid, and each grid cell lists the candidates that can
be the optimum in it (least error over the cell at most the cell's own bound, and the
same LP test over the cell); the decision computes z's cell and scans its list
(:mod:`pzc.codegen.emit_error`). Without grids the C scans each whole table.

The tube (a family with a ``margin``) is :mod:`pzc.codegen.law`'s: the next step's boxes
are the boxes of z where each action can be chosen, moved by Phi[:, k] V[a] and widened by
the margin (:func:`pzc.codegen.law.successor_boxes`), with each kept sequence's region in
b bounded by its window of step 2 (where e_i <= U, and its final box), which holds its
Voronoi cell. That bound is loose: the tube grows quickly (docs/onboard.md).

Refused, with a message: ``limit charges`` (E-unsupported), ``--format q15``
(E-argument), and more candidate tails than the generation's budget or more candidates
of one box than MAX_CELL_TESTS cell tests (:class:`pzc.codegen.law.LawRefused`, E-refused:
a wide box, where every sequence is the nearest somewhere, is refused at once).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from pzc.codegen import law as level_law
from pzc.codegen.charges import ChargeCount
from pzc.codegen.family import StateBox
from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError
from pzc.solvers.exact import final_tolerance
from pzc.task.switched import Objective, SwitchedTask

FORMATS = ("double", "float32")
#: grid cells per row of a z-box for the bound of step 1 (at most 4096 in all)
BOUND_GRID = 32
#: near sequences tried per grid cell for the bound, and competitors per cell test
NEAR = 8
COMPETITORS = 48
#: candidates of one box of states that may be tested for a cell (one LP each; refused beyond)
MAX_CELL_TESTS = 10_000
#: relative slack on the cell test's right-hand sides (keeps borderline sequences)
LP_SLACK = 1e-9
#: rounds of step 2's generation at most (U grows GROWTH-fold while its survivors give no
#: bound, up to the U that prunes nothing)
GENERATION_ROUNDS = 40
GROWTH = 16.0


@dataclass(frozen=True)
class ErrorTable:
    """The candidates of decision step k after level ``prev`` in the law's order: sequence i
    meets the final box at z when lower[i] <= z <= upper[i] (infinite on target-only rows)
    and has error sum_r w_r (z_r + d[i, r])^2."""

    k: int
    prev: int
    d: np.ndarray  # (C, R) c - target
    lower: np.ndarray  # (C, R)
    upper: np.ndarray  # (C, R)
    plans: np.ndarray  # (C, N - k)

    def __len__(self) -> int:
        return int(self.d.shape[0])

    def take(self, idx) -> "ErrorTable":
        idx = np.asarray(idx, int)
        return replace(self, d=self.d[idx], lower=self.lower[idx], upper=self.upper[idx], plans=self.plans[idx])

    def errors(self, z: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(P, C) the error of every candidate at each z (P, R)."""
        return np.einsum("pcr,r->pc", (z[:, None, :] + self.d[None, :, :]) ** 2, w)

    def feasible(self, z: np.ndarray) -> np.ndarray:
        """(P, C) does candidate i meet the final box at z?"""
        return np.all((self.lower[None] <= z[:, None]) & (z[:, None] <= self.upper[None]), axis=2)


@dataclass(frozen=True)
class ErrorLaw(level_law.Law):
    """A :class:`pzc.codegen.law.Law` whose tables are :class:`ErrorTable` s: the C emitter
    (:mod:`pzc.codegen.emit_error`), the check (:func:`pzc.codegen.error_check.check`) and
    the certificate read it."""

    weights: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (R,) w_r of eq 2.9
    targets: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (R,)
    boxed: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # (R,) rows with a box
    #: per table (k, p), the grid cells of the C's search (:class:`Buckets`)
    buckets: dict = field(default_factory=dict)

    def verification_points(self, total: int, rng) -> tuple[list, int]:
        """As :meth:`pzc.codegen.law.Law.verification_points`, volumes in units of each
        step's own z-range (the rows need not have a tolerance)."""
        out = [(k, x) for k in range(len(self.tube)) for b in self.tube[k]
               for x in level_law.states_of(self.M[k], b, b.corners())]
        corners = len(out)
        per = math.ceil(max(total - corners, 0) / len(self.tube))
        for k, step in enumerate(self.tube):
            hull = level_law.hull_zbox(step)
            unit = np.maximum(hull.hi - hull.lo, 1e-300)
            vol = np.array([np.prod((b.hi - b.lo) / unit + 1e-9) for b in step])
            which = rng.choice(len(step), per, p=vol / vol.sum())
            for i, b in enumerate(step):
                m = int((which == i).sum())
                if m:
                    out += [(k, x) for x in level_law.states_of(self.M[k], b, b.sample(m, rng))]
        return out, corners

    def decide(self, k: int, x: np.ndarray) -> tuple[int, Optional[np.ndarray]]:
        """(action, plan) by the C law's rule in double: the least error among the
        candidates of table (k, level before) meeting the final box, ties to the first
        in the table's order; (-1, None) without one."""
        table = self.tables.get((k, self.prev_mode(x)))
        if table is None or not len(table):
            return -1, None
        z = (self.M[k] @ x)[None, :]
        err = np.where(table.feasible(z)[0], table.errors(z, self.weights)[0], np.inf)
        if not np.isfinite(err).any():
            return -1, None
        i = int(np.argmin(err))
        return int(table.plans[i, 0]), table.plans[i]


def refuse_format(task: str, fmt: str) -> PzcError:
    return PzcError(Diagnostic(Code.ARGUMENT, f"the least-error law of task '{task}' is generated in "
                               f"double or float32, not {fmt}", expected="--format double|float32",
                               help="q15 windows are bounded for the energy laws only"))


def final_rows(task: SwitchedTask, box: StateBox):
    """(rows, Phi (R, N), M_k per k (R, nx), targets, weights, lo_w, hi_w, boxed) over every
    final line of the actuator (eq 2.7): the target-only lines have infinite windows, the
    boxed ones the exact solvers' acceptance tolerance added (as :mod:`pzc.codegen.law`)."""
    rows, Phi, maps, lo, hi = level_law.final_maps(task, box, every_line=True)
    boxed = np.array([r.is_box for r in rows])
    scale = np.abs(Phi).sum(axis=1) * max(abs(float(m.b[0])) for m in task.modes)
    tol = np.where(boxed, final_tolerance(np.where(boxed, lo, 0), np.where(boxed, hi, 0), scale), 0.0)
    weights = np.array([1.0 if r.weight is None else float(r.weight) for r in rows])
    targets = np.array([r.target for r in rows])
    return rows, Phi, maps, targets, weights, lo - tol, hi + tol, boxed


@dataclass
class _Step:
    """What step k's generation shares: the rows' data and the level maps."""

    task: SwitchedTask
    Phi: np.ndarray
    maps: list
    t: np.ndarray
    w: np.ndarray
    lo_w: np.ndarray
    hi_w: np.ndarray
    V: np.ndarray
    E: np.ndarray


def _generate(s: _Step, k: int, hull, U: float):
    """Step 2: the tails from step k that can end within sqrt(U / w_r) of the target on
    every row and inside the final box, from some state of the z-box ``hull``."""
    half = np.sqrt(U / s.w)
    lo = np.maximum(s.lo_w, s.t - half)
    hi = np.minimum(s.hi_w, s.t + half)
    return level_law.generate_tails(s.task, s.Phi, s.maps, lo, hi, {k: hull}, s.V, s.E, starts=[k])[k]


def _bound(d: np.ndarray, w: np.ndarray, b, grid: int = BOUND_GRID) -> float:
    """Step 1: an upper bound on the least error over the z-box b, from the points -d of
    sequences feasible on all of b (inf without one)."""
    from scipy.spatial import cKDTree

    if not len(d):
        return math.inf
    R = b.lo.size
    G = max(2, min(grid, int(round(4096 ** (1.0 / R)))))
    edges = [np.linspace(b.lo[r], b.hi[r], G + 1) for r in range(R)]
    lo = np.stack(np.meshgrid(*[e[:-1] for e in edges], indexing="ij"), -1).reshape(-1, R)
    hi = np.stack(np.meshgrid(*[e[1:] for e in edges], indexing="ij"), -1).reshape(-1, R)
    sw = np.sqrt(w)
    tree = cKDTree(-d * sw)
    near = min(NEAR, len(d))
    _, idx = tree.query((lo + hi) / 2 * sw, k=near)
    idx = idx.reshape(len(lo), near)
    dd = d[idx]  # (cells, near, R)
    # the largest error over a cell is at a corner: per row the larger of the two ends
    worst = np.maximum((lo[:, None, :] + dd) ** 2, (hi[:, None, :] + dd) ** 2) @ w
    return float(worst.min(axis=1).max())


def _least_error(d: np.ndarray, w: np.ndarray, b) -> np.ndarray:
    """(C,) each sequence's least error over the z-box b (rows are separable)."""
    z = np.clip(-d, b.lo, b.hi)
    return ((z + d) ** 2) @ w


def _cell_meets(i: int, d: np.ndarray, lower, upper, w: np.ndarray, b, rivals: np.ndarray) -> bool:
    """Step 4: does {z in b, lower_i <= z <= upper_i : e_i(z) <= e_j(z) for j in rivals}
    hold a point? z = b.lo + (b.hi - b.lo) u with u in [0, 1] (well scaled), rows
    normalised, right-hand sides loosened by LP_SLACK."""
    from scipy.optimize import linprog

    span = np.maximum(b.hi - b.lo, 1e-300)
    lo_u = np.clip((np.maximum(lower, b.lo) - b.lo) / span, 0, 1)
    hi_u = np.clip((np.minimum(upper, b.hi) - b.lo) / span, 0, 1)
    if np.any(lo_u > hi_u):
        return False
    if not rivals.size:
        return True
    # e_i - e_j = sum_r w_r (2 z_r (d_ir - d_jr) + d_ir^2 - d_jr^2) <= 0
    A = 2 * w * (d[i] - d[rivals]) * span  # per u
    rhs = (w * (d[rivals] ** 2 - d[i] ** 2)).sum(axis=1) - (2 * w * (d[i] - d[rivals]) * b.lo).sum(axis=1)
    norm = np.maximum(np.abs(A).sum(axis=1), 1e-300)
    rhs = rhs / norm + LP_SLACK
    res = linprog(np.zeros(b.lo.size), A_ub=A / norm[:, None], b_ub=rhs,
                  bounds=list(zip(lo_u, hi_u)), method="highs")
    return res.status == 0


def screened(d, lower, upper, w, b, U: float) -> np.ndarray:
    """Step 3 over the z-box b: the sequences that meet the final box somewhere in b and
    whose least error over b is within the bound U."""
    live = np.all((upper >= b.lo) & (lower <= b.hi), axis=1) & (_least_error(d, w, b) <= U * (1 + 1e-9))
    return np.flatnonzero(live)


def relevant(d, lower, upper, w, b, U: float, idx: Optional[np.ndarray] = None) -> np.ndarray:
    """Steps 3-4 over the z-box b: indices of the sequences that can be the optimum in b
    (U inf: every sequence meeting the final box somewhere in b is screened); ``idx``
    the step-3 screen if already taken."""
    idx = screened(d, lower, upper, w, b, U) if idx is None else idx
    if idx.size <= 1:
        return idx
    sure = _nearest_on_grid(d, lower, upper, w, b, idx)
    keep = [i for i in idx if i in sure or
            _cell_meets(i, d, lower[i], upper[i], w, b, _rivals(i, d, lower, upper, w, b, idx))]
    return np.array(sorted(keep), int)


def _rivals(i: int, d, lower, upper, w, b, idx: np.ndarray) -> np.ndarray:
    """The COMPETITORS sequences of ``idx`` nearest to i (weighted, in d) among those meeting
    the final box on all of the part of b where i meets it: wherever i is the optimum,
    they are feasible, so i must be no worse than each of them there."""
    lo, hi = np.maximum(b.lo, lower[i]), np.minimum(b.hi, upper[i])
    whole = idx[np.all((lower[idx] <= lo) & (hi <= upper[idx]), axis=1)]
    whole = whole[whole != i]
    if whole.size > COMPETITORS:
        dist = ((d[whole] - d[i]) ** 2) @ w
        whole = whole[np.argpartition(dist, COMPETITORS)[:COMPETITORS]]
    return whole


def _nearest_on_grid(d, lower, upper, w, b, idx, grid: int = BOUND_GRID) -> set:
    """The sequences of ``idx`` that are the optimum at a grid point of b (kept without a
    cell test: they are the optimum somewhere)."""
    R = b.lo.size
    G = max(2, min(grid, int(round(4096 ** (1.0 / R)))))
    axes = [np.linspace(b.lo[r], b.hi[r], G) for r in range(R)]
    z = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, R)
    t = ErrorTable(0, 0, d[idx], lower[idx], upper[idx], np.zeros((idx.size, 0), int))
    out = set()
    for s in range(0, len(z), 256):
        err = np.where(t.feasible(z[s:s + 256]), t.errors(z[s:s + 256], w), np.inf)
        ok = np.isfinite(err).any(axis=1)
        out |= set(idx[np.argmin(err[ok], axis=1)].tolist())
    return out


def _refuse_unbounded(task: SwitchedTask, k: int) -> PzcError:
    return level_law.LawRefused(Diagnostic(
        Code.REFUSED, f"task '{task.name}': at step {k} the bound on the least error did not settle "
        f"in {GENERATION_ROUNDS} generations", expected="a narrower `family` box",
        help="narrow the `family` box or widen the final box (`+- TOL`)"))


def step_candidates(s: _Step, k: int, boxes: list):
    """(tails, {p: [(box, kept indices into tails, U)]}): steps 1-4 of the module
    docstring at decision step k over the z-boxes ``boxes`` (each after its level p)."""
    hull = level_law.hull_zbox(boxes)
    U, cover = _start_bound(s, k, hull), _covering_bound(s, k, hull)
    for _ in range(GENERATION_ROUNDS):
        tails = _generate(s, k, hull, U)
        bounds = {i: _box_bound(s, tails, b, U >= cover) for i, b in enumerate(boxes)}
        worst = max(bounds.values())
        if worst <= U or U >= cover:  # the latter: every sequence meeting the final box generated
            break
        U = min(worst * (1 + 1e-9) if math.isfinite(worst) else GROWTH * U, cover)
    else:
        raise _refuse_unbounded(s.task, k)
    out, seen = {}, {}
    for i, b in enumerate(boxes):
        legal = np.flatnonzero(np.isfinite(s.E[b.prev, tails.first]) & np.isfinite(tails.cost))
        key = (b.lo.tobytes(), b.hi.tobytes(), legal.tobytes())
        if key not in seen:  # boxes of z alike after levels with the same legal sequences
            d = tails.offset[legal] - s.t
            lower, upper = s.lo_w - tails.offset[legal], s.hi_w - tails.offset[legal]
            live = screened(d, lower, upper, s.w, b, bounds[i]) if bounds[i] > -math.inf else legal[:0]
            if live.size > MAX_CELL_TESTS:  # one LP each: a deterministic budget, not a clock
                raise level_law.too_many_candidates(s.task, live.size, k, MAX_CELL_TESTS, "be the nearest")
            kept = legal[relevant(d, lower, upper, s.w, b, bounds[i], live)]
            seen[key] = kept
        out.setdefault(b.prev, []).append((b, seen[key], bounds[i]))
    return tails, out


def _box_bound(s: _Step, tails, b, complete: bool) -> float:
    """Step 1 over the z-box b after its level: inf when no generated sequence meets the
    final box from all of b; -inf when ``complete`` (every legal sequence generated) and
    none meets it anywhere in b (nothing to store there)."""
    legal = np.isfinite(s.E[b.prev, tails.first]) & np.isfinite(tails.cost)
    lower, upper = s.lo_w - tails.offset, s.hi_w - tails.offset
    if complete and not (legal & np.all((upper >= b.lo) & (lower <= b.hi), axis=1)).any():
        return -math.inf
    every = legal & np.all((lower <= b.lo) & (b.hi <= upper), axis=1)
    return _bound(tails.offset[every] - s.t, s.w, b)


def _covering_bound(s: _Step, k: int, hull) -> float:
    """The U whose windows of step 2 hold every final signal reachable from the z-box
    (the exact range of z + c, eq 2.7): generated with it, nothing is pruned but by the
    final box."""
    c_lo = np.minimum.reduce([s.Phi[:, k:] * v for v in s.V]).sum(axis=1)
    c_hi = np.maximum.reduce([s.Phi[:, k:] * v for v in s.V]).sum(axis=1)
    reach = np.maximum(np.abs(hull.lo + c_lo - s.t), np.abs(hull.hi + c_hi - s.t))
    return float(np.max(s.w * reach ** 2)) * (1 + 1e-6)


def _start_bound(s: _Step, k: int, hull) -> float:
    """The first U of step 2: the error of a weighted half-diagonal of the z-box (at least
    a millionth of the largest possible error)."""
    half = (hull.hi - hull.lo) / 2
    U = float((half ** 2) @ s.w)
    spread = np.abs(s.Phi).sum(axis=1) * np.max(np.abs(s.V))
    return max(U, 1e-6 * float((spread ** 2) @ s.w), 1e-300)


def build_error_law(task: SwitchedTask, box: StateBox, kind: str = "receding", fmt: str = "double",
                    progress=None) -> ErrorLaw:
    """The least-error law of ``task`` from the family box at step 0 over its tube (a
    family with ``margin``) or the family box at every step (without one)."""
    assert task.objective is Objective.ERROR
    if fmt not in FORMATS:
        raise refuse_format(task.name, fmt)
    if task.charge_limit is not None:
        raise PzcError(Diagnostic(Code.UNSUPPORTED, f"task '{task.name}' limits the chargings: the "
                                  "charges left are a state the law's input x does not carry",
                                  expected="a task without a charge limit",
                                  help="remove the `limit charges` line"))
    N = task.steps
    steps = [0] if kind == "open-loop" else list(range(N))
    rows, Phi, maps, t, w, lo_w, hi_w, boxed = final_rows(task, box)
    V = np.array([float(m.b[0]) for m in task.modes])
    s = _Step(task, Phi, maps, t, w, lo_w, hi_w, V, legality(task))
    follows_loop = box.margin is not None
    tube = [level_law.first_boxes(box, maps[0], V)] if follows_loop else \
        [level_law.first_boxes(box, maps[k], V) for k in steps]  # the family box at every step
    unit = np.maximum(tube[0][0].hi - tube[0][0].lo, 1e-300)
    tables, screened = {}, 0
    for k in steps:
        tails, per_level = step_candidates(s, k, list(tube[k]))
        nexts = []
        for p, parts in per_level.items():
            keep = np.unique(np.concatenate([idx for _, idx, _ in parts])) if parts else np.zeros(0, int)
            screened += int(sum(idx.size for _, idx, _ in parts))
            tables[(k, p)] = _table(k, p, tails, keep, s)
            if follows_loop and k + 1 in steps:
                for b, idx, U_b in parts:
                    nexts += _successors(s, k, b, tails, idx, U_b)
        if follows_loop and k + 1 in steps:
            tube.append(level_law.merge_boxes(nexts, unit) if nexts else
                        [replace(b, lo=b.lo + Phi[:, k] * V[b.prev], hi=b.hi + Phi[:, k] * V[b.prev])
                         for b in tube[k]])
        if progress:
            progress(k + 1, len(steps))
    whole = level_law.hull_box([b.x for step in tube for b in step])
    for (k, p), tb in tables.items():  # the number format's rounding, on the boxed rows only
        margin = np.where(boxed, level_law.rounding_margin(
            maps[k], level_law.hull_box([b.x for b in tube[k]]), fmt, None), 0.0)
        tables[(k, p)] = _ordered(replace(tb, lower=tb.lower + margin, upper=tb.upper - margin))
    stats = {"relevant": screened, "stored": sum(len(tb) for tb in tables.values()),
             "tube_boxes": [len(st) for st in tube]}
    return ErrorLaw(task.name, kind, whole, task.mode_names, V, tuple(str(r.signal) for r in rows),
                    tuple(maps), tables, N, True, stats, tuple(tuple(st) for st in tube),
                    weights=w, targets=t, boxed=boxed)


def legality(task: SwitchedTask) -> np.ndarray:
    """L[a, b]: 0 where level b may follow a (an edge, its guard), inf elsewhere."""
    M = len(task.modes)
    L = np.full((M, M), np.inf)
    values = task.mode_values()
    for a, b, _ in task.edges():
        if task.modes[b].allows(values[a]):
            L[a, b] = 0.0
    return L


def _table(k: int, p: int, tails, keep: np.ndarray, s: _Step) -> ErrorTable:
    off = tails.offset[keep]
    return ErrorTable(k, p, off - s.t, s.lo_w - off, s.hi_w - off, tails.plans[keep])


def with_buckets(law: ErrorLaw, max_cells: int = 64) -> ErrorLaw:
    """The law with each table's search grid (:class:`Buckets`, at most ``max_cells``
    cells; without grids the C scans a whole table). Tables alike (after levels with the
    same legal sequences) share one grid."""
    buckets, alike = {}, {}
    for (k, p), tb in law.tables.items():
        if not len(tb):
            continue
        b = level_law.hull_zbox([b for b in law.tube[k] if b.prev == p] or law.tube[k])
        key = (tb.d.tobytes(), tb.lower.tobytes(), tb.upper.tobytes(), b.lo.tobytes(), b.hi.tobytes())
        if key not in alike:
            alike[key] = Buckets.of(tb, b, law.weights, max_cells)
        buckets[(k, p)] = alike[key]
    return replace(law, buckets=buckets)


def _ordered(t: ErrorTable) -> ErrorTable:
    """The table in the law's order: the plans in lexicographic order."""
    if not len(t):
        return t
    return t.take(np.lexsort(tuple(t.plans.T[::-1])))


#: grid cells of a table at most, and the list length the grid is refined towards;
#: `pzc codegen` tries GRID_CELLS in turn (the finest that fits --max-bytes; none: the C
#: scans each whole table)
MAX_BUCKET_CELLS = 64
GRID_CELLS = (64, 16, 4)
BUCKET_LIST = 4
#: each grid cell's list is computed over the cell widened by this share of its width on
#: each side, so that the rounding of the C's cell index cannot pick a cell missing the optimum
BUCKET_WIDEN = 1e-3


@dataclass(frozen=True)
class Buckets:
    """The C's search grid of one table: ``n`` cells per row over the z-box [lo, hi]; cell
    (i_0, .., i_R-1) (row-major) lists ``members[start[c]:start[c + 1]]`` (candidate
    indices, ascending). Exact: a candidate optimal at some z of the cell has error there
    at most the cell's bound U_c (the least over the candidates meeting the final box on
    all of the cell of their largest error over it, at a corner), so its least error over
    the cell is at most U_c, and it meets the final box at z: it is listed. A z outside
    the box goes to the nearest cell (the law is exact over its boxes only)."""

    lo: np.ndarray
    hi: np.ndarray
    n: int
    start: np.ndarray
    members: np.ndarray

    @staticmethod
    def of(t: ErrorTable, b, w: np.ndarray, max_cells: int = MAX_BUCKET_CELLS) -> "Buckets":
        """The coarsest grid (n a power of 2) whose lists hold at most BUCKET_LIST
        candidates, or the finest of at most ``max_cells`` cells."""
        R = b.lo.size
        n = 1
        start, members = np.array([0, len(t)]), np.arange(len(t))
        while len(t) > BUCKET_LIST and (2 * n) ** R <= max_cells:
            n *= 2
            start, members = _bucket_lists(t, b, w, n)
            if int(np.max(np.diff(start))) <= BUCKET_LIST:
                break
        return Buckets(b.lo.copy(), b.hi.copy(), n, start, members)


def _bucket_lists(t: ErrorTable, b, w: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(start, members) of the grid of n cells per row over the z-box b: per cell, the
    candidates meeting the final box somewhere in it whose least error over it is at
    most its bound U (:func:`_cell_bound`)."""
    R = b.lo.size
    h = np.maximum(b.hi - b.lo, 1e-300) / n
    start, members = [0], []
    for idx in np.ndindex(*(n,) * R):
        i = np.array(idx)
        lo = b.lo + i * h - BUCKET_WIDEN * h
        hi = b.lo + (i + 1) * h + BUCKET_WIDEN * h
        meets = np.all((t.upper >= lo) & (t.lower <= hi), axis=1)
        U = _cell_bound(t, lo, hi, w)
        least = ((np.clip(-t.d, lo, hi) + t.d) ** 2) @ w
        near = np.flatnonzero(meets & (least <= U * (1 + 1e-9)))
        members += _in_cell(t, near, level_law.ZBox(0, lo, hi, None), w).tolist()
        start.append(len(members))
    return np.array(start, int), np.array(members, int)


#: sub-cells per row of a grid cell for its bound
SUB_CELLS = 4


def _in_cell(t: ErrorTable, near: np.ndarray, q, w: np.ndarray) -> np.ndarray:
    """Of the candidates ``near`` (a superset of those optimal somewhere in the z-box q),
    those whose cell meets q: the optimum at a sample point of q is kept, any other one
    after the LP of step 4 against the others meeting the final box on all of q."""
    if near.size <= 1:
        return near
    axes = [np.linspace(q.lo[r], q.hi[r], 9) for r in range(q.lo.size)]
    z = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, q.lo.size)
    sub = t.take(near)
    err = np.where(sub.feasible(z), sub.errors(z, w), np.inf)
    ok = np.isfinite(err).any(axis=1)
    sure = set(np.argmin(err[ok], axis=1).tolist())
    every = np.arange(near.size)
    keep = [j for j in every if j in sure or
            _cell_meets(j, sub.d, sub.lower[j], sub.upper[j], w, q, _rivals(j, sub.d, sub.lower, sub.upper, w, q, every))]
    return near[np.array(keep, int)]


def _cell_bound(t: ErrorTable, lo: np.ndarray, hi: np.ndarray, w: np.ndarray) -> float:
    """An upper bound on the optimum over the z-box [lo, hi]: over SUB_CELLS sub-boxes per
    row, the largest of each sub-box's least (over the candidates meeting the final box on
    all of it) largest error (at a corner); inf where no candidate meets it on a sub-box."""
    R = lo.size
    g = (hi - lo) / SUB_CELLS
    worst = -np.inf
    for idx in np.ndindex(*(SUB_CELLS,) * R):
        a = lo + np.array(idx) * g
        c = a + g
        whole = np.all((t.lower <= a) & (c <= t.upper), axis=1)
        if not whole.any():
            if np.all((t.upper >= a) & (t.lower <= c), axis=1).any():
                return np.inf  # the final box met in part of the sub-cell only: no bound
            continue  # no candidate meets the final box there: nothing to bound
        err = np.maximum((a + t.d[whole]) ** 2, (c + t.d[whole]) ** 2) @ w
        worst = max(worst, float(err.min()))
    return worst


def _successors(s: _Step, k: int, b, tails, idx: np.ndarray, U: float) -> list:
    """The boxes of step k+1 that box b leads to (:func:`pzc.codegen.law.successor_boxes`):
    each kept sequence's region in b lies in its window of step 2 (e_i(z) <= U) and its
    final box; with a rounding margin beyond any window (1e300) every window holding a
    cell may be chosen there, which is the nearest-point rule's superset."""
    if not idx.size:
        return []
    off = tails.offset[idx]
    half = np.sqrt(U / s.w)
    lower = np.maximum(s.lo_w - off, -(off - s.t) - half)
    upper = np.minimum(s.hi_w - off, -(off - s.t) + half)
    windows = level_law.Table(k, b.prev, lower, upper, np.zeros(idx.size), tails.plans[idx],
                              np.zeros(idx.size, np.int64))  # no charge limit (refused above)
    return level_law.successor_boxes(s.task, b, windows, np.arange(idx.size), s.maps, k, s.Phi, s.V,
                                     np.full(s.w.size, 1e300), ChargeCount.of(s.task, "receding"))

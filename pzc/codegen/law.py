"""The on-board law: per decision step, the candidate sequences and their polytopes.

Why a small table is an exact law (thesis chapter III model). On a circuit with fixed
levels every mode sets the actuator node to its level, c(k) = b_m (eqs 3.16-3.17 with
A_m = 0), so for a fixed remaining sequence sigma of n = N - k steps the final signals
are affine in the plant state x at step k (eq 2.7):

    s(N) = S A^n x + sum_j Phi_n[:, j] b_{sigma_j} = M_k x + c_sigma,

with M_k = S A^n shared by every sequence of step k: only the offset c_sigma differs.
Its final-box rows lo <= M_k x + c_sigma <= hi are a polytope in x (a slab per final
line), and its cost is a constant (the edge energies of eq 2.5 / eq 3.12 or the switch
count), given the mode applied before step k. The exact optimum at x is the cheapest
sequence whose polytope contains x. The law stores, for each step k and previous mode p,
candidate sequences in cost order with their windows [lower, upper] on z = M_k x, and
returns the first that holds: a few multiply-adds and compares.

Which sequences are stored (each step keeps exactness, or says that it only measures it):

1. Generation, exact. The legal sequences are built backwards from the last step (a
   tail from step j+1 extended by the mode at step j, as the meet-in-the-middle search
   of :mod:`pzc.solvers.dp_finite` extends its halves), and a tail is dropped as soon as
   no start step k <= j can bring it into the box: its offset plus the exact range of
   any prefix contribution (a per-row interval, eq 2.7) misses the interval hull of the
   needed offsets [lo - max M_k x, hi - min M_k x] over the box. Only provably useless
   tails go, so every sequence feasible somewhere in the box survives (the extension is
   the one the meet-in-the-middle halves use, written here for tails of every length).
   Two exact prunings run with it. (a) Cost bound (:class:`CostBound`): the cheap
   sequences (cost up to a cap, generated first) bound the optimum from above on a grid
   of cells of z = M_k x; a tail whose least possible cost, over every prefix, exceeds
   the bound on every cell it could serve is never the optimum. (b) Merging
   (:func:`merge_duplicates`): of tails with the same first mode and equal offsets the
   cheapest stays; that is also the dominance by cost and offset, since windows of one
   width hold one another only when their offsets agree.
2. LP test, exact. A survivor is relevant at step k when its polytope meets the box: an
   LP (scipy's HiGHS) over x in the box. Irrelevant ones can never be chosen.
3. Dominance, exact. A candidate whose window, clipped to the exact z-range of the box,
   lies inside the union of the windows before it in cost order is never the first
   feasible one, so it is dropped (:func:`undominated`; the union test is exact for
   boxes), so "inside" is proved, never guessed.
   After 1-3 the table is exact: every point of the box where a feasible sequence exists
   gets a cheapest one (ties go to the first in a fixed order).
4. Reduction, measured. Only when more candidates pass the screen of step 1 than
   ``max_candidates`` (pzc.codegen.EXACT_LIMIT: the LPs of step 2 would be too many), the
   candidates are cut instead to those that are the first feasible at sample points of the box
   (the corners and random points, refined in rounds with the misses of fresh points).
   Points between the samples may then get a dearer sequence or none: exactness is then
   measured by :mod:`pzc.codegen.exactness`, not proved, and the law says so.

The tube (which states each step's table must serve). The family box holds at the first
decision only; the later ones are served over the tube of the law's own closed loop. In
the coordinates of the free final response z = M_k x (the final signals without further
input) a step is a translation, z(k+1) = z(k) + Phi[:, k] V[a] (eq 2.7 with eq 3.1), so
the tube is kept as boxes of z per step, each after one level (:class:`ZBox`): step 0
has the family box's z-range after each level; each box of step k is cut into cells by
the windows of the candidates the law can pick there, and for each action a the hull of
the cells where the (rounded) C law can apply a, moved by Phi[:, k] V[a] and widened by
the family's per-step ``margin`` (|M_(k+1)| w), is a box of step k+1
(:func:`successor_boxes`); boxes after the same level are merged when their hull is no
larger than the two (:func:`merge_boxes`). Each step's tables are exact over the union
of its boxes (steps 2-3 per box), so a closed loop disturbed by at most the margin per
step stays in the tube and gets the exact decision while a feasible sequence exists.

Number formats: the C law evaluates z = M_k x in the chosen format. Its windows are
shrunk by a bound on that rounding (float32; q15 computes exact integers at the int16
state it reads, :mod:`pzc.codegen.q15`), so whatever it picks meets the final box in
double precision; near a window's edge it may pick a dearer sequence (measured).

Case 2 (a continuous circuit state: the coefficient of the node voltages depends on the
sequence) is :mod:`pzc.codegen.law_affine`; `minimize error` (the nearest stored
sequence, not a constant cost) is :mod:`pzc.codegen.law_error`.

A charge limit (`limit charges K`, eq 3.21; :mod:`pzc.codegen.charges`): the closings
still allowed are one more entry of x, ``charges.left``. Every tail carries its closings
and every candidate of table (k, p) its total after mode p; the law skips a candidate
that needs more than are left. The prunings keep exactness by dropping a candidate only
for one that needs at most as many closings (the merging of equal offsets keeps every
tail that no cheaper one with at most as many closings replaces; the cost bound of step 1 is kept per
charges-left value and a tail is judged by the bound of the closings it needs at least;
the dominance of step 3 covers a window only with candidates needing at most as many),
and the tube and the measured reduction take the union over the charges-left values.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from pzc.codegen.charges import ChargeCount, pareto
from pzc.codegen.family import StateBox
from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError
from pzc.solvers.exact import final_tolerance
from pzc.task.switched import Objective, SwitchedTask

#: legal tails kept at once during the backward generation (refused beyond)
MAX_PATHS = 2 ** 22
#: sample points per decision step for the measured reduction (step 4)
REDUCTION_SAMPLES = 3000
REFINE_ROUNDS = 4
EPS32 = 2.0 ** -24


@dataclass(frozen=True)
class Table:
    """The candidates of one decision step k after previous mode ``prev``, in the order
    the law tries them (cost, then sequence): sequence i holds at x when
    lower[i] <= M_k x <= upper[i] row by row."""

    k: int
    prev: int
    lower: np.ndarray  # (C, R)
    upper: np.ndarray  # (C, R)
    cost: np.ndarray  # (C,)
    plans: np.ndarray  # (C, N - k) mode indices
    charges: np.ndarray  # (C,) closings of the supply switch after mode prev (0 without a limit)

    def __len__(self) -> int:
        return int(self.cost.shape[0])

    def take(self, idx) -> "Table":
        idx = np.asarray(idx, int)
        return replace(self, lower=self.lower[idx], upper=self.upper[idx], cost=self.cost[idx],
                       plans=self.plans[idx], charges=self.charges[idx])

    def within(self, left: float) -> "Table":
        """The candidates that need at most ``left`` closings (in the same order)."""
        return self.take(np.flatnonzero(self.charges <= left + 1e-9))


@dataclass(frozen=True)
class Law:
    """Everything the C emitter and the exactness check need."""

    task: str
    kind: str  # "receding" or "open-loop"
    box: StateBox
    actions: tuple[str, ...]
    voltages: np.ndarray  # (M,) each level's voltage: the previous level is read from u
    rows: tuple[str, ...]  # the final lines, "signal" per row
    M: tuple[np.ndarray, ...]  # per step k: (R, nx) map z = M_k x
    tables: dict  # (k, prev) -> Table
    steps: int
    exact: bool  # True when steps 1-3 alone built it (no measured reduction)
    stats: dict = field(default_factory=dict)
    #: per decision step, the boxes of states the law is exact over (the tube of its closed
    #: loop, each box after one level; ``box`` is the hull of all, the range the number
    #: format holds); tube[0] is the family box after each level
    tube: tuple[tuple[StateBox, ...], ...] = ()
    #: per final row, the half width of its window with the exact solvers' acceptance
    #: tolerance (the unit a q15 law's rows are scaled to, pzc.codegen.q15)
    tolerance: Optional[np.ndarray] = None
    #: the charge limit's count (pzc.codegen.charges): x's entries after the box's
    charges: Optional[ChargeCount] = None

    @property
    def state_names(self) -> tuple[str, ...]:
        """``pzc_state_names``: the box's entries, then the charge limit's."""
        return self.box.names + (self.charges.names if self.charges else ())

    def tube_json(self) -> list:
        """Per decision step, its boxes (certificate.json ``tube``): the level before, the
        range of each final line's free response and the plant states' ranges."""
        return [[{"after": self.actions[b.prev],
                  "free_final": {self.box.names[int(r)]: [float(a), float(c)] for r, a, c in zip(self.rows, b.lo, b.hi)},
                  "state": {n: [float(a), float(c)] for n, a, c in
                            zip(b.x.names[:b.x.plant], b.x.lo, b.x.hi)}} for b in step]
                for step in self.tube]

    def verification_points(self, total: int, rng) -> tuple[list, int]:
        """((k, x) pairs, how many are corners): the corners of every tube box at every
        step, then ``total`` random points at least, spread evenly over the steps and, in
        a step, over its boxes by their volume (in units of the final tolerances)."""
        out = [(k, x) for k in range(len(self.tube)) for b in self.tube[k]
               for x in self._entries(states_of(self.M[k], b, b.corners()), True, rng)]
        corners = len(out)
        per = math.ceil(max(total - corners, 0) / len(self.tube))
        for k, step in enumerate(self.tube):
            unit = np.maximum(np.max([t.upper[0] - t.lower[0] for t in self.tables.values() if len(t)]
                                     or [np.ones(len(self.rows))], axis=0), 1e-300)
            vol = np.array([np.prod((b.hi - b.lo) / unit + 1e-9) for b in step])
            which = rng.choice(len(step), per, p=vol / vol.sum())
            for i, b in enumerate(step):
                m = int((which == i).sum())
                if m:
                    out += [(k, x) for x in self._entries(states_of(self.M[k], b, b.sample(m, rng)), False, rng)]
        return out, corners

    def _entries(self, xs: np.ndarray, corners: bool, rng) -> np.ndarray:
        """States with the charge limit's entries (each corner at each end of charges.left)."""
        if not self.charges or not self.charges.names:
            return xs
        return self.charges.extend(xs, len(xs) if corners else 0, rng)[0]

    @property
    def sequences(self) -> int:
        return int(sum(len(t) for t in self.tables.values()))

    def prev_mode(self, x: np.ndarray) -> int:
        """The level applied before: the one nearest the actuator voltage x[-1]."""
        return int(np.argmin(np.abs(self.voltages - x[self.box.plant])))

    def decide(self, k: int, x: np.ndarray) -> tuple[int, Optional[np.ndarray]]:
        """(action, plan) as the C law decides in double; (-1, None) without a feasible one."""
        table = self.tables.get((k, self.prev_mode(x)))
        if table is None or not len(table):
            return -1, None
        z = self.M[k] @ x[:self.box.size]
        ok = np.all((table.lower <= z) & (z <= table.upper), axis=1)
        if self.charges and self.charges.names:
            ok &= self.charges.allowed(table.charges, x, self.box.size)[0]
        if not ok.any():
            return -1, None
        i = int(np.argmax(ok))
        return int(table.plans[i, 0]), table.plans[i]


def _refuse(message: str, help: str = "") -> PzcError:
    return PzcError(Diagnostic(Code.UNSUPPORTED, message, expected="a task on a circuit with "
                               "fixed levels minimising energy or switches",
                               help=help))


def check_supported(task: SwitchedTask, box: StateBox) -> None:
    if not box.levels:
        raise _refuse(f"task '{task.name}' has a circuit with a continuous state (thesis Case 2): "
                      "the on-board law is generated for circuits with fixed levels",
                      "use a circuit of `level` lines")
    if task.objective not in (Objective.ENERGY, Objective.SWITCHES):
        raise _refuse(f"task '{task.name}' minimises {task.objective.value}: the law stores "
                      "sequences with a constant cost", "use `minimize energy` or `minimize switches`")


# ----------------------------------------------------------------------------- pieces
def edge_costs(task: SwitchedTask) -> np.ndarray:
    """E[a, b]: the objective of one step entering mode b after a (inf where illegal)."""
    M = len(task.modes)
    E = np.full((M, M), np.inf)
    values = task.mode_values()
    for a, b, d in task.edges():
        if task.modes[b].allows(values[a]):
            E[a, b] = float(d["switch"]) if task.objective == "switches" \
                else task.step_energy(a, b, values[a])
    return E


def final_maps(task: SwitchedTask, box: StateBox, every_line: bool = False):
    """(rows, Phi (R, N), M_k per k (R, nx), lo, hi) for the boxed final lines (eq 2.7),
    or for every final line (``every_line``: the least-error law's targets too)."""
    ld = task.actuators[0]
    rows = [r for r in ld.final if every_line or r.is_box]
    sig = [r.signal for r in rows]
    Phi = task.input_map(ld)[sig]
    A, S, N = ld.plant.A, ld.plant.S, task.steps
    maps = []
    for k in range(N + 1):
        Mk = np.zeros((len(rows), box.size))
        Mk[:, :box.plant] = (S @ np.linalg.matrix_power(A, N - k))[sig]
        maps.append(Mk)
    lo = np.array([r.lo for r in rows])
    hi = np.array([r.hi for r in rows])
    return rows, Phi, maps, lo, hi


def z_range(Mk: np.ndarray, box) -> tuple[np.ndarray, np.ndarray]:
    """Exact per-row min and max of M_k x over the box (interval arithmetic is exact for
    one linear form over a box); a :class:`ZBox` of the tube gives its own range."""
    if isinstance(box, ZBox):
        return box.lo.copy(), box.hi.copy()
    a, b = Mk * box.lo, Mk * box.hi
    return np.minimum(a, b).sum(axis=1), np.maximum(a, b).sum(axis=1)


class LawRefused(PzcError):
    """The method refuses the family: its deterministic candidate budget ran out
    (E-refused). The input stands, so `pzc codegen` exits 1, as a refusing back end does."""

    exit_code = 1


@dataclass
class _Tails:
    offset: np.ndarray  # (P, R)
    cost: np.ndarray  # (P,) objective of the steps after the first (edges inside the tail)
    plans: np.ndarray  # (P, len) modes
    charges: np.ndarray  # (P,) closings of the edges inside the tail (0 without a limit)

    @property
    def first(self) -> np.ndarray:
        return self.plans[:, 0]

    def take(self, mask) -> "_Tails":
        return _Tails(self.offset[mask], self.cost[mask], self.plans[mask], self.charges[mask])


def min_plus_paths(E: np.ndarray, n: int) -> list[np.ndarray]:
    """D[m][p, b]: the least objective of m steps entered from mode p whose last mode is b
    (m = 1..n; D[0] unused): the least-cost prefix of a tail, feasibility ignored."""
    D = [np.full_like(E, np.inf), E.copy()]
    for _ in range(2, n + 1):
        D.append(np.min(D[-1][:, :, None] + E[None, :, :], axis=1))
    return D


def _rect_cells(lo: np.ndarray, hi: np.ndarray, zmin, h, G: int, inside: bool):
    """Cell index ranges [i0, i1] per row of the z-boxes [lo, hi] (P, R): the cells lying
    wholly inside them (``inside``) or the cells meeting them; i1 < i0 when none."""
    a, b = (lo - zmin) / h, (hi - zmin) / h
    if inside:
        i0, i1 = np.ceil(a), np.floor(b) - 1
    else:
        i0, i1 = np.floor(a), np.floor(b)
    i0, i1 = np.clip(i0, 0, G - 1).astype(int), np.clip(i1, -1, G - 1).astype(int)
    return i0, i1, i1 >= i0


class CostBound:
    """An upper bound on the optimum at step k after mode p, per cell of a grid over the
    exact z-range [zmin_k, zmax_k] of z = M_k x over the box of step k (G cells per final row): the
    least cost of a known sequence whose window holds the whole cell, inf where none is
    known. It is a true bound wherever it is finite: every state x with M_k x in the cell
    has that sequence feasible, so its optimum costs no more.

    Why pruning with it keeps the law exact: a tail T from step j, started at step k <= j
    after mode p, serves at most the z-box where some prefix can bring it into the final
    box, and every sequence through it costs at least LB = D[j-k+1][p, first] + cost(T)
    (:func:`min_plus_paths`, with the edge objectives >= 0). If LB exceeds the largest
    bound over the cells meeting that z-box, every state T could serve has a cheaper
    feasible sequence: T is never the optimum there (ties excepted, which the law may break
    either way) and is dropped.

    Under a charge limit the bound is kept per charges-left value b the law serves (from
    the sequences needing at most b closings), and T is judged by the bound of the least
    value that allows the closings inside it: every sequence through T needs at least
    those, and a bound only falls as more closings are left."""

    def __init__(self, maps, boxes: dict, E, grid: int, count: ChargeCount):
        self.maps, self.E, self.G, self.count = maps, E, grid, count
        self.ranges = {k: z_range(maps[k], b) for k, b in boxes.items()}
        self.h = {k: np.maximum((zx - zn) / grid, 1e-300) for k, (zn, zx) in self.ranges.items()}
        self.ub = {}  # (k, p, charges-left value) -> grid of bounds (G,)*R

    def add(self, k: int, tails: "_Tails", lo_w, hi_w) -> None:
        """Bounds from the full sequences ``tails`` starting at step k."""
        G, R = self.G, lo_w.size
        zmin = self.ranges[k][0]
        i0, i1, some = _rect_cells(lo_w - tails.offset, hi_w - tails.offset, zmin, self.h[k], G, True)
        whole = np.all(some, axis=1)
        corners = list(np.ndindex(*(2,) * R))
        for p, b in ((p, b) for p in range(self.E.shape[0]) for b in self.count.budgets):
            cost = self.E[p, tails.first] + tails.cost
            ub = np.full((G,) * R, np.inf)
            ok = whole & np.isfinite(cost) & (self.count.CH[p, tails.first] + tails.charges <= b)
            for level in np.unique(cost[ok]):
                sel = ok & (cost == level)
                diff = np.zeros((G + 1,) * R)
                for c in corners:  # an R-dimensional difference array of the rectangles
                    idx = tuple(np.where(np.array(c, bool)[r], i1[sel, r] + 1, i0[sel, r]) for r in range(R))
                    np.add.at(diff, idx, (-1) ** sum(c))
                for r in range(R):
                    diff = np.cumsum(diff, axis=r)
                covered = diff[(slice(0, G),) * R] > 0
                ub = np.where(np.isinf(ub) & covered, level, ub)
            self.ub[(k, p, b)] = ub

    def useless(self, k: int, p: int, lo: np.ndarray, hi: np.ndarray, lb: np.ndarray,
                charges: np.ndarray) -> np.ndarray:
        """(P,) mask of the tails whose least cost ``lb`` exceeds every bound over the
        cells meeting their z-boxes [lo, hi] (the part inside the z-range), the bound of
        the charges-left value that allows the tails' own closings ``charges``."""
        level = self.count.level_of(charges)
        out = np.zeros(lb.shape, bool)
        for b in np.unique(level):
            sel = level == b
            out[sel] = self._useless(self.ub.get((k, p, int(b))), k, lo[sel], hi[sel], lb[sel])
        return out

    def _useless(self, ub, k: int, lo: np.ndarray, hi: np.ndarray, lb: np.ndarray) -> np.ndarray:
        if ub is None or not np.isfinite(ub).any():
            return np.zeros(lb.shape, bool)
        G, R = self.G, ub.ndim
        zmin, zmax = self.ranges[k]
        i0, i1, some = _rect_cells(np.maximum(lo, zmin), np.minimum(hi, zmax), zmin, self.h[k], G, False)
        top = np.full(lb.shape, -np.inf)
        levels = np.unique(ub)[::-1]  # inf first
        undecided = np.all(some, axis=1)
        for level in levels:
            if not undecided.any():
                break
            sat = np.pad(ub >= level, [(1, 0)] * R).astype(np.int64)
            for r in range(R):
                sat = np.cumsum(sat, axis=r)
            count = np.zeros(lb.shape, np.int64)
            for c in np.ndindex(*(2,) * R):  # inclusion-exclusion over the box corners
                idx = tuple(np.where(np.array(c, bool)[r], i1[:, r] + 1, i0[:, r]) for r in range(R))
                count += (-1) ** (R - sum(c)) * sat[idx]
            hit = undecided & (count > 0)
            top[hit] = level
            undecided &= ~hit
        return np.isfinite(top) & (lb > top + 1e-12 * np.abs(top))


def merge_duplicates(tails: "_Tails", quantum: np.ndarray) -> "_Tails":
    """Of tails with the same first mode whose offsets agree to ``quantum`` (a millionth
    of the final lines' acceptance tolerance), keep the cheapest (then the first in plan
    order), and of the dearer ones those that need fewer closings than every cheaper one
    (:func:`pzc.codegen.charges.pareto`; without a limit: the cheapest only). Exact: any
    prefix that brings a dropped one into the final box brings a kept one there too (up
    to the quantum, far inside the acceptance tolerance of the exact solvers), enters it
    by the same edge, costs no more and needs no more closings: the dropped one is never
    needed. (Dominance by cost and offset: with windows all of one width, a tail's window
    holds another's only when their offsets agree, so this is that dominance test.)"""
    if len(tails.cost) < 2:
        return tails
    key = np.column_stack([tails.first.astype(float), np.round(tails.offset / quantum)])
    order = np.lexsort(tuple(tails.plans.T[::-1]) + (tails.charges, tails.cost) + tuple(key.T[::-1]))
    k = key[order]
    first_of_group = np.ones(len(order), bool)
    first_of_group[1:] = np.any(k[1:] != k[:-1], axis=1)
    return tails.take(np.sort(order[pareto(first_of_group, tails.charges[order])]))


def too_many_candidates(task: SwitchedTask, count: int, step: int, limit: int, can: str) -> "LawRefused":
    """The generators' deterministic budget: more than ``limit`` candidate tails from ``step``."""
    return LawRefused(Diagnostic(
        Code.REFUSED, f"the family box of task '{task.name}' keeps {count:,} candidate sequences "
        f"from step {step} (limit {limit:,})", expected="a narrower `family` box or a shorter horizon",
        help=f"every sequence that can {can} from some state of the box is a candidate; narrow the "
             "box where the controller really operates"))


def generate_tails(task, Phi, maps, lo_w, hi_w, boxes: dict, V, E, max_paths=MAX_PATHS, progress=None,
                   cost_cap: float = np.inf, bound: Optional[CostBound] = None, starts=None,
                   count: Optional[ChargeCount] = None):
    """Step 1: {j: _Tails} of the legal sequences from step j that can end in the box from
    some state of the box of a start step k <= j (see the module docstring), built
    backwards from step N-1 down to the first of ``starts`` (default every step); ``boxes``
    maps each start step k to the box of states at k. ``cost_cap`` keeps only tails whose
    own objective is at most it (exact for "every sequence of cost <= cap": edge
    objectives are >= 0); ``bound`` drops the tails it proves useless
    (:class:`CostBound`). Tails of equal offset are merged (:func:`merge_duplicates`).
    Each tail counts the closings inside it (``count``, default the receding law's);
    one needing more than the largest charges-left value served is dropped (it is never
    legal)."""
    count = ChargeCount.of(task, "receding") if count is None else count
    N, R = task.steps, Phi.shape[0]
    M = len(V)
    starts = sorted(range(N) if starts is None else starts)
    need_lo, need_hi = {}, {}  # interval hull of the offsets start step k needs
    for k in starts:
        zmin, zmax = z_range(maps[k], boxes[k])
        need_lo[k] = lo_w - zmax
        need_hi[k] = hi_w - zmin
    step_min = np.minimum.reduce([Phi * v for v in V])  # (R, N) least contribution per step
    step_max = np.maximum.reduce([Phi * v for v in V])
    quantum = 1e-6 * (hi_w - lo_w)
    D = min_plus_paths(E, N + 1) if bound is not None else None
    out = {}
    tails = _Tails(np.zeros((1, R)), np.zeros(1), np.zeros((1, 0), np.int16), np.zeros(1, np.int64))
    for j in range(N - 1, starts[0] - 1, -1):
        parts = []
        for a in range(M):
            if j == N - 1:
                sel = np.zeros(1, int)
                inner, closings = np.zeros(1), np.zeros(1, np.int64)
            else:
                inner_cost = E[a, tails.first] + tails.cost
                inner_charges = count.CH[a, tails.first] + tails.charges
                sel = np.flatnonzero((inner_cost <= cost_cap) & (inner_charges <= count.budgets[-1]))
                inner, closings = inner_cost[sel], inner_charges[sel]
            plans = np.concatenate([np.full((sel.size, 1), a, np.int16), tails.plans[sel]], axis=1)
            parts.append(_Tails(tails.offset[sel] + Phi[:, j] * V[a], inner, plans, closings))
        tails = _Tails(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("offset", "cost", "plans", "charges")))
        keep = np.zeros(len(tails.cost), bool)
        for k in (k for k in starts if k <= j):  # some start step k <= j must be able to use the tail
            pre_lo = step_min[:, k:j].sum(axis=1)
            pre_hi = step_max[:, k:j].sum(axis=1)
            hits = np.all((tails.offset + pre_hi >= need_lo[k]) & (tails.offset + pre_lo <= need_hi[k]),
                          axis=1)
            if bound is None:
                keep |= hits
                continue
            todo = np.flatnonzero(hits & ~keep)
            if not todo.size:
                continue
            lo_z = lo_w - tails.offset[todo] - pre_hi
            hi_z = hi_w - tails.offset[todo] - pre_lo
            for p in range(M):
                lb = D[j - k + 1][p, tails.first[todo]] + tails.cost[todo]
                usable = np.isfinite(lb) & ~bound.useless(k, p, lo_z, hi_z, lb, tails.charges[todo])
                keep[todo[usable]] = True
        tails = merge_duplicates(tails.take(keep), quantum)
        if len(tails.cost) > max_paths:
            raise too_many_candidates(task, len(tails.cost), j, max_paths, "be the optimum")
        out[j] = tails
        if progress:
            progress(N - j, N)
    return out


def cost_bound(task, Phi, maps, lo_w, hi_w, boxes: dict, V, E, count: ChargeCount, grid: int = 32,
               rounds: int = 3):
    """The :class:`CostBound` of the cheap sequences: every legal sequence of cost at most
    a cap (the dearest single step, doubled while the bound still has unknown cells at
    the first start step of ``boxes`` and the cheap sequences stay few), generated exactly by
    :func:`generate_tails` with ``cost_cap``. None when an edge objective is negative
    (the lower bounds of the pruning need them >= 0) or no step costs anything."""
    finite = E[np.isfinite(E)]
    if finite.size == 0 or finite.min() < 0 or finite.max() <= 0:
        return None
    R = Phi.shape[0]
    grid = max(2, min(grid, int(round(4096 ** (1.0 / R)))))
    cap, bound = float(finite.max()), None
    for _ in range(rounds):
        try:
            cheap = generate_tails(task, Phi, maps, lo_w, hi_w, boxes, V, E, max_paths=MAX_PATHS // 8,
                                   cost_cap=cap * (1 + 1e-9), starts=list(boxes), count=count)
        except LawRefused:
            break
        bound = CostBound(maps, boxes, E, grid, count)
        for k in boxes:
            bound.add(k, cheap[k], lo_w, hi_w)
        first = min(boxes)
        if all(np.isfinite(bound.ub[(first, p, count.budgets[-1])]).all() for p in range(len(V))
               if np.isfinite(E[p]).any()):
            break
        cap *= 2
    return bound


def meets_box(Mk, lower, upper, box: StateBox) -> np.ndarray:
    """Step 2: (C,) does lower <= M_k x <= upper hold for some x in the box? One LP each
    (HiGHS), after the exact per-row interval screen."""
    from scipy.optimize import linprog

    zmin, zmax = z_range(Mk, box)
    ok = np.all((upper >= zmin) & (lower <= zmax), axis=1)
    if Mk.shape[0] <= 1 or isinstance(box, ZBox):
        return ok  # one row, or a box of z itself: the interval screen is exact
    A = np.vstack([Mk[:, :box.plant], -Mk[:, :box.plant]])
    bounds = list(zip(box.lo[:box.plant], box.hi[:box.plant]))
    for i in np.flatnonzero(ok):
        res = linprog(np.zeros(box.plant), A_ub=A, b_ub=np.concatenate([upper[i], -lower[i]]),
                      bounds=bounds, method="highs")
        ok[i] = res.status == 0
    return ok


def undominated(table: Table, Mk, box: StateBox, level: Optional[np.ndarray] = None) -> np.ndarray:
    """Step 3: (C,) mask of the candidates that the earlier ones (cheaper or equal) do not
    cover. Candidate i can only hold where z = M_k x lies in its window clipped to the
    exact z-range of the box, Q_i; when the union of the earlier windows covers Q_i, i is
    never the first feasible one. The test is exact for axis-aligned windows: the edges
    of the earlier windows cut Q_i into cells that each window holds wholly or not at all
    (on its inside), so checking each cell's centre decides coverage; the cells' shared
    faces are covered too, the windows being closed. Under a charge limit only the
    earlier ones allowed wherever i is cover it (``level``: per candidate the least
    charges-left value that allows it, :meth:`ChargeCount.level_of`)."""
    zmin, zmax = z_range(Mk, box)
    lo_i = np.maximum(table.lower, zmin)
    hi_i = np.minimum(table.upper, zmax)
    level = np.zeros(len(table)) if level is None else level
    keep = np.ones(len(table), bool)
    kept: list[int] = []
    for i in range(len(table)):
        if kept:
            K = np.array(kept)
            K = K[level[K] <= level[i]]
            meets = np.all((table.lower[K] <= hi_i[i]) & (lo_i[i] <= table.upper[K]), axis=1)
            if meets.any() and _covered(lo_i[i], hi_i[i], table.lower[K[meets]], table.upper[K[meets]]):
                keep[i] = False
                continue
        kept.append(i)
    return keep


def _covered(lo: np.ndarray, hi: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    """Does the union of the boxes [lower_j, upper_j] cover the box [lo, hi]?"""
    axes = []
    for r in range(lo.size):
        if hi[r] <= lo[r]:
            axes.append(np.array([lo[r]]))
            continue
        cuts = np.concatenate([[lo[r], hi[r]], lower[:, r], upper[:, r]])
        cuts = np.unique(cuts[(cuts >= lo[r]) & (cuts <= hi[r])])
        axes.append((cuts[1:] + cuts[:-1]) / 2)
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, lo.size)
    for s in range(0, centres.shape[0], 4096):
        c = centres[s:s + 4096]
        inside = np.all((lower[None, :, :] <= c[:, None, :]) & (c[:, None, :] <= upper[None, :, :]), axis=2)
        if not inside.any(axis=1).all():
            return False
    return True


def first_feasible(table: Table, z: np.ndarray, block: int = 512) -> np.ndarray:
    """(P,) index of the first candidate whose window holds z (points, R); -1 for none."""
    out = np.full(z.shape[0], -1)
    if not len(table):
        return out
    for s in range(0, z.shape[0], block):
        zz = z[s:s + block]
        ok = np.all((table.lower[None, :, :] <= zz[:, None, :]) & (zz[:, None, :] <= table.upper[None, :, :]),
                    axis=2)
        hit = ok.any(axis=1)
        out[s:s + block] = np.where(hit, np.argmax(ok, axis=1), -1)
    return out


def _cost_at(table: Table, idx: np.ndarray) -> np.ndarray:
    """The cost of candidate idx per point (inf for -1: none feasible)."""
    if not len(table):
        return np.full(idx.shape, np.inf)
    return np.where(idx >= 0, table.cost[np.maximum(idx, 0)], np.inf)


def reduce_sampled(table: Table, Mk, box: StateBox, rng, samples=REDUCTION_SAMPLES,
                   rounds=REFINE_ROUNDS) -> np.ndarray:
    """Step 4 (measured, not proved): the candidates that are the first feasible at a
    sample point of the box (corners, random points, then misses of fresh points)."""
    if not len(table):
        return np.zeros(0, int)
    pts = np.vstack([box.corners(), box.sample(samples, rng)])
    chosen = set(first_feasible(table, pts @ Mk.T).tolist()) - {-1}
    for _ in range(rounds):
        pts = box.sample(samples, rng)
        want = first_feasible(table, pts @ Mk.T)
        sub = table.take(sorted(chosen))
        got = first_feasible(sub, pts @ Mk.T)
        got_cost = _cost_at(sub, got)
        want_cost = _cost_at(table, want)
        miss = set(want[(got_cost > want_cost)].tolist()) - {-1}
        if not miss:
            break
        chosen |= miss
    return np.array(sorted(chosen), int)


def rounding_margin(Mk: np.ndarray, box: StateBox, fmt: str, scales: Optional[np.ndarray],
                    tolerance: Optional[np.ndarray] = None) -> np.ndarray:
    """(R,) a bound on |z_C - M_k x| for the C evaluation in format ``fmt`` over the box:
    float32 adds nx + 2 roundings of magnitude up to sum |M x| (and the stored window);
    q15 is exact integers at the int16 state it is given, each row in its own Q format,
    whose proved margin is :func:`pzc.codegen.q15.rounding` (``scales``: the entries'
    magnitudes, a larger scale only enlarges it; ``tolerance`` the rows' half widths)."""
    mag = np.abs(Mk) @ np.maximum(np.abs(box.lo), np.abs(box.hi))
    if fmt == "double":
        return 4 * (box.size + 2) * 2.0 ** -53 * (mag + 1e-300)
    if fmt == "float32":
        return 2 * (box.size + 3) * EPS32 * mag
    from pzc.codegen import q15
    from pzc.codegen.emit_c import q15_state_scale

    return q15.rounding(Mk, q15_state_scale(-scales, scales), box.plant, tolerance)


def candidate_tails(task: SwitchedTask, boxes: dict, progress=None, count: Optional[ChargeCount] = None):
    """(rows, maps, lo_w, hi_w, V, E, tails): the final maps, the final windows widened by
    the exact solvers' acceptance tolerance, the level voltages, the edge objectives and
    the tails of step 1 for the start steps of ``boxes`` (step -> its box of states),
    pruned by the cost bound of the cheap sequences (closings counted by ``count``,
    default the receding law's)."""
    count = ChargeCount.of(task, "receding") if count is None else count
    first = next(iter(boxes.values()))
    rows, Phi, maps, lo, hi = final_maps(task, first.x if isinstance(first, ZBox) else first)
    scale = np.abs(Phi).sum(axis=1) * max(abs(float(m.b[0])) for m in task.modes)
    tol = final_tolerance(lo, hi, scale)
    lo_w, hi_w = lo - tol, hi + tol
    V = np.array([float(m.b[0]) for m in task.modes])
    E = edge_costs(task)
    bound = cost_bound(task, Phi, maps, lo_w, hi_w, boxes, V, E, count)
    tails = generate_tails(task, Phi, maps, lo_w, hi_w, boxes, V, E, progress=progress, bound=bound, count=count,
                           starts=list(boxes))
    return rows, maps, lo_w, hi_w, V, E, tails


def screened_tables(k: int, tails: _Tails, Mk, box: StateBox, lo_w, hi_w, E, count: ChargeCount) -> dict:
    """{(k, p): Table} of the tails from step k whose windows meet the exact z-range of
    the box (the interval screen), per previous mode p, in cost order (then sequence);
    those needing more closings after p than the law ever has left are not legal."""
    lower, upper = lo_w - tails.offset, hi_w - tails.offset
    zmin, zmax = z_range(Mk, box)
    live = np.all((upper >= zmin) & (lower <= zmax), axis=1)
    out = {}
    for p in range(E.shape[0]):
        cost = E[p, tails.first] + tails.cost
        charges = count.CH[p, tails.first] + tails.charges
        idx = np.flatnonzero(live & np.isfinite(cost) & (charges <= count.budgets[-1]))
        order = idx[np.lexsort(tuple(tails.plans[idx].T[::-1]) + (cost[idx],))]
        out[(k, p)] = Table(k, p, lower[order], upper[order], cost[order], tails.plans[order], charges[order])
    return out


#: boxes of one decision step's tube kept apart at most (more are merged, least growth first)
MAX_TUBE_BOXES = 48
#: z-cells of one box beyond which :func:`successor_boxes` bounds by whole windows instead
MAX_CELLS = 250_000


@dataclass(frozen=True)
class ZBox:
    """One box of the tube at a decision step k: the states x, after level ``prev``, whose
    free final response z = M_k x (the final signals with no further input, eq 2.7) lies
    in [lo, hi] row by row; ``x`` bounds their plant states (the law's number format must
    hold them). The law's decision depends on x only through z and the level, so it is
    exact for every such state."""

    prev: int
    lo: np.ndarray  # (R,)
    hi: np.ndarray
    x: StateBox

    def corners(self) -> np.ndarray:
        """(2^R, R) the corners of the z-box."""
        R = self.lo.size
        bits = (np.arange(2 ** R)[:, None] >> np.arange(R)[None, :]) & 1
        return np.where(bits, self.hi, self.lo)

    def sample(self, count: int, rng) -> np.ndarray:
        """(count, R) points drawn uniformly over the z-box."""
        return rng.uniform(self.lo, self.hi, (count, self.lo.size))


def states_of(Mk: np.ndarray, zb: ZBox, z: np.ndarray) -> np.ndarray:
    """(P, nx) a state of ``zb`` for each free final response z (P, R): the plant states
    x = M_k^+ z (the one state when z determines it), the node at the level's voltage."""
    n = zb.x.plant
    out = np.tile((zb.x.lo + zb.x.hi) / 2, (z.shape[0], 1))
    out[:, :n] = z @ np.linalg.pinv(Mk[:, :n]).T
    return out


def first_boxes(box: StateBox, M0: np.ndarray, V) -> list[ZBox]:
    """The tube at step 0: the free final responses of the family box, after each level."""
    lo, hi = z_range(M0, box)
    return [ZBox(p, lo, hi, _at_level(box, box.lo[:box.plant], box.hi[:box.plant], v)) for p, v in enumerate(V)]


def _at_level(box: StateBox, lo, hi, v: float) -> StateBox:
    return replace(box, lo=np.concatenate([lo, [v]]), hi=np.concatenate([hi, [v]]))


def successor_boxes(task: SwitchedTask, zb: ZBox, t: "Table", chosen, maps, k: int, Phi, V,
                    rounding: np.ndarray, count: ChargeCount) -> list[ZBox]:
    """The boxes of step k+1 that box ``zb`` of step k leads to. From z = M_k x, the
    action a gives z' = M_{k+1} (A x + B V[a]) = z + Phi[:, k] V[a] (eq 2.7: the free final
    response only gains the input's contribution), so the image of a z-box is the z-box
    moved by Phi[:, k] V[a]. For each action a the law can apply somewhere in zb, the
    hull of the cells of zb where it can apply it (:func:`_cells_of`), moved so, widened
    by the family's per-step margin w (|M_{k+1}| w: the most a disturbance of w per entry
    moves z'), after level a. The plant states are bounded by the image A x + B V[a] ± w
    of the box's (eq 3.1, interval arithmetic) and, where z determines x, by
    M_{k+1}^-1 z'. Under a charge limit the cells are those of every charges-left value
    (the candidates allowed there), joined per action."""
    plant = task.actuators[0].plant
    n = zb.x.plant
    A, B = plant.A, np.asarray(plant.B, float).reshape(-1)
    w = zb.x.step_margin[:n]
    M1 = maps[k + 1][:, :n]
    wz = np.abs(M1) @ w
    ax_lo, ax_hi = interval_image(A, zb.x.lo[:n], zb.x.hi[:n])
    square = M1.shape[0] == n and np.linalg.cond(M1) < 1e12
    out = []
    for a, (lo, hi) in sorted(_cells_per_budget(zb, t.take(np.asarray(chosen, int)), rounding, count).items()):
        lo, hi = lo + Phi[:, k] * V[a] - wz, hi + Phi[:, k] * V[a] + wz
        xlo, xhi = ax_lo + B * V[a] - w, ax_hi + B * V[a] + w
        if square:
            ilo, ihi = interval_image(np.linalg.inv(M1), lo, hi)
            xlo, xhi = np.maximum(xlo, ilo), np.minimum(xhi, ihi)
        out.append(ZBox(a, lo, hi, _at_level(zb.x, xlo, xhi, V[a])))
    return out


def _cells_per_budget(zb: ZBox, t: "Table", rounding: np.ndarray, count: ChargeCount) -> dict:
    """:func:`_cells_of` for each set of candidates a charges-left value allows, the
    hulls joined per action."""
    out: dict = {}
    for idx in count.subsets(t.charges):
        for a, (lo, hi) in _cells_of(zb, t.take(idx), rounding).items():
            out[a] = (np.minimum(out[a][0], lo), np.maximum(out[a][1], hi)) if a in out else (lo, hi)
    return out


def _cells_of(zb: ZBox, t: "Table", rounding: np.ndarray) -> dict:
    """{action: (lo, hi)}: the hull of the z-cells of ``zb`` where the law can apply the
    action. The windows of the candidates ``t`` (those the law can pick in zb) cut zb
    into cells, each wholly inside or outside every window (and every window shrunk by
    twice the format's ``rounding``, :func:`rounding_margin`). In a cell the C law can
    pick a candidate whose window holds the cell, up to the first one whose shrunk window
    holds it (that one it finds feasible whatever the rounding). Beyond MAX_CELLS cells,
    each action's hull is that of its candidates' windows clipped to zb."""
    first = t.plans[:, 0]
    if not len(t):
        return {}
    cuts = []
    for r in range(zb.lo.size):
        c = np.concatenate([[zb.lo[r], zb.hi[r]], t.lower[:, r], t.upper[:, r],
                            t.lower[:, r] + 2 * rounding[r], t.upper[:, r] - 2 * rounding[r]])
        cuts.append(np.unique(c[(c >= zb.lo[r]) & (c <= zb.hi[r])]))
    cells = int(np.prod([max(len(c) - 1, 1) for c in cuts]))
    if cells > MAX_CELLS or cells * len(t) > 8 * MAX_CELLS:
        lo, hi = np.maximum(t.lower, zb.lo), np.minimum(t.upper, zb.hi)
        return {int(a): (lo[first == a].min(axis=0), hi[first == a].max(axis=0)) for a in np.unique(first)}
    edges = [(c[:-1], c[1:]) if len(c) > 1 else (c, c) for c in cuts]
    lo_z = np.stack(np.meshgrid(*[e[0] for e in edges], indexing="ij"), -1).reshape(-1, len(cuts))
    hi_z = np.stack(np.meshgrid(*[e[1] for e in edges], indexing="ij"), -1).reshape(-1, len(cuts))
    mid = (lo_z + hi_z) / 2
    inside = np.all((t.lower[None] <= mid[:, None]) & (mid[:, None] <= t.upper[None]), axis=2)
    sure = np.all((t.lower[None] + 2 * rounding <= mid[:, None]) & (mid[:, None] <= t.upper[None] - 2 * rounding),
                  axis=2)
    possible = inside & ~(np.cumsum(sure, axis=1) - sure > 0)  # none after the first sure one
    out = {}
    for a in np.unique(first):
        sel = np.any(possible[:, first == a], axis=1)
        if sel.any():
            out[int(a)] = (lo_z[sel].min(axis=0), hi_z[sel].max(axis=0))
    return out


def interval_image(A: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Per entry, the exact range of A x over the box [lo, hi]."""
    Ap, An = np.maximum(A, 0), np.minimum(A, 0)
    return Ap @ lo + An @ hi, Ap @ hi + An @ lo


def merge_boxes(boxes: list[ZBox], unit: np.ndarray, limit: int = MAX_TUBE_BOXES) -> list[ZBox]:
    """Fewer boxes holding the same states: two boxes after the same level are replaced by
    their hull when it is no larger than the two together (volumes in units of ``unit``
    per final line), and beyond ``limit`` boxes the pair whose hull adds the least volume
    is merged, until ``limit`` remain. Merging only enlarges the set the law is exact over."""
    boxes = list(boxes)

    def vol(lo, hi):
        return float(np.prod(np.maximum(hi - lo, 0) / unit + 1e-9))

    while len(boxes) > 1:
        best, pair = np.inf, None
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[j]
                if a.prev != b.prev:
                    continue
                g = vol(np.minimum(a.lo, b.lo), np.maximum(a.hi, b.hi)) - vol(a.lo, a.hi) - vol(b.lo, b.hi)
                if g < best:
                    best, pair = g, (i, j)
        if pair is None or (best > 0 and len(boxes) <= limit):
            break
        a, b = boxes[pair[0]], boxes[pair[1]]
        merged = ZBox(a.prev, np.minimum(a.lo, b.lo), np.maximum(a.hi, b.hi),
                      replace(a.x, lo=np.minimum(a.x.lo, b.x.lo), hi=np.maximum(a.x.hi, b.x.hi)))
        boxes = [c for t, c in enumerate(boxes) if t not in pair] + [merged]
    return boxes


def in_boxes(t: Table, boxes: list[ZBox], exact: bool, rng, count: ChargeCount) -> tuple[np.ndarray, list]:
    """Steps 2-4 over a union of z-boxes: (mask of the candidates of ``t`` the law keeps,
    per box the indices of those it can pick there). Per box, the exact interval screen
    (a window meets the box), then either (``exact``) the union dominance of step 3, which
    drops a candidate where the earlier windows cover it (:func:`undominated`): dropped in
    every box, it is never chosen in the union, and the candidates covering it in a box are
    kept (they are not dropped there); or step 4, the measured reduction, of the
    candidates each charges-left value allows."""
    keep = np.zeros(len(t), bool)
    chosen_in = []
    eye = np.eye(t.lower.shape[1])
    for b in boxes:
        live = np.flatnonzero(np.all((t.upper >= b.lo) & (t.lower <= b.hi), axis=1))
        sub = t.take(live)
        if exact:
            chosen = live[undominated(sub, eye, b, count.level_of(sub.charges))]
        else:
            chosen = live[np.unique(np.concatenate([np.zeros(0, int)] + [
                idx[reduce_sampled(sub.take(idx), eye, b, rng)] for idx in count.subsets(sub.charges)]))]
        keep[chosen] = True
        chosen_in.append(chosen)
    return keep, chosen_in


def build_law(task: SwitchedTask, box: StateBox, kind: str = "receding", fmt: str = "double",
              max_candidates: Optional[int] = None, seed: int = 0, progress=None) -> Law:
    """The law of ``task`` from the family box ``box`` at step 0 (:func:`build_law_with`).
    A q15 law's rounding depends on the scales of its state, the magnitudes of the whole
    tube, which the tube itself depends on (weakly, through the rounding of the choice
    near window edges, and through the int16 reading it covers,
    :func:`pzc.codegen.q15.read_as_given`): it is built from the scales of the float32
    law's tube (with 2^-12 of headroom), and again from its own until its tube fits the
    scales it was built with."""
    if fmt != "q15":
        return build_law_with(task, box, kind, fmt, max_candidates, seed, progress)
    from pzc.codegen.q15 import read_as_given

    law = build_law_with(task, box, kind, "float32", max_candidates, seed, progress)
    for _ in range(3):
        scales = state_scales(law.box) * (1 + 2.0 ** -12)
        given = read_as_given(box, scales, task.actuators[0].plant.A)
        law = build_law_with(task, given, kind, fmt, max_candidates, seed, progress, scales)
        if np.all(state_scales(law.box) <= scales):
            return law
    raise LawRefused(Diagnostic(Code.REFUSED, f"the q15 tube of task '{task.name}' does not settle "
                                "on the scales of its state", expected="--format float32 or double"))


def state_scales(box: StateBox) -> np.ndarray:
    """The magnitude of each entry over the box (1 where it is 0): the q15 scales."""
    scales = np.maximum(np.abs(box.lo), np.abs(box.hi))
    return np.where(scales > 0, scales, 1.0)


def build_law_with(task: SwitchedTask, box: StateBox, kind: str, fmt: str,
                   max_candidates: Optional[int], seed: int, progress,
                   scales: Optional[np.ndarray] = None) -> Law:
    """The law over the tube of its closed loop (steps 1-4 of the module docstring), built
    forward: the boxes of step k give the candidates of step k, the candidates the law can
    pick in each box give the boxes of step k+1 (:func:`successor_boxes`,
    :func:`merge_boxes`). At most ``max_candidates`` sequences are screened per step for
    the exact steps 2-3 (None: no limit); beyond it step 4 cuts that step's tables.
    ``scales``: the q15 scales the rounding is bounded with (None: the tube's own)."""
    check_supported(task, box)
    rng = np.random.default_rng(seed)
    N = task.steps
    closings = ChargeCount.of(task, kind)
    steps = [0] if kind == "open-loop" else list(range(N))
    rows, Phi, maps, lo, hi = final_maps(task, box)
    V = np.array([float(m.b[0]) for m in task.modes])
    unit = np.maximum(hi - lo, 1e-300)
    follows_loop = box.margin is not None  # a family with a margin: the closed loop's tube
    tube = [first_boxes(box, maps[0], V)] if follows_loop else [fixed_tube(task, box)[k] for k in steps]
    tables, relevant, generated, exact = {}, 0, {}, True
    for k in steps:
        hull = hull_zbox(tube[k])
        _, _, lo_w, hi_w, V, E, tails = candidate_tails(task, {k: hull}, count=closings)
        generated[k] = int(len(tails[k].cost))
        screened = screened_tables(k, tails[k], maps[k], hull, lo_w, hi_w, E, closings)
        mine = {p: [b for b in tube[k] if b.prev == p] for (_, p) in screened}
        count = sum(int(np.all((t.upper >= b.lo) & (t.lower <= b.hi), axis=1).sum())
                    for (_, p), t in screened.items() for b in mine[p])
        relevant += count
        step_exact = max_candidates is None or count <= max_candidates
        exact &= step_exact
        nexts = []
        for (_, p), t in screened.items():
            keep, chosen = in_boxes(t, mine[p], step_exact, rng, closings)
            if follows_loop and k + 1 in steps:
                for b, c in zip(mine[p], chosen):
                    rounding = rounding_margin(maps[k], b.x, fmt, scales, (hi_w - lo_w) / 2)
                    nexts += successor_boxes(task, b, t, c, maps, k, Phi, V, rounding, closings)
            tables[(k, p)] = t.take(np.flatnonzero(keep))
        if follows_loop and k + 1 in steps:
            tube.append(merge_boxes(nexts, unit) if nexts else
                        [replace(b, lo=b.lo + Phi[:, k] * V[b.prev], hi=b.hi + Phi[:, k] * V[b.prev]) for b in tube[k]])
        if progress:
            progress(k + 1, len(steps))
    whole = hull_box([b.x for step in tube for b in step])
    scales = state_scales(whole) if scales is None else np.maximum(scales, state_scales(whole))
    for (k, p), t in tables.items():  # the number format's rounding, over the states of step k
        margin = rounding_margin(maps[k], hull_box([b.x for b in tube[k]]), fmt, scales, (hi_w - lo_w) / 2)
        tables[(k, p)] = replace(t, lower=t.lower + margin, upper=t.upper - margin)
    stats = {"relevant": relevant, "stored": sum(len(t) for t in tables.values()), "generated": generated,
             "tube_boxes": [len(s) for s in tube]}
    return Law(task.name, kind, whole, task.mode_names, V, tuple(str(r.signal) for r in rows),
               tuple(maps), tables, N, exact, stats, tuple(tuple(step) for step in tube), (hi_w - lo_w) / 2, closings)


def fixed_tube(task: SwitchedTask, box: StateBox) -> tuple:
    """A tube holding the same box of states at every step (the free final responses of
    ``box`` at each step, after each level): the reference over a box of the caller's."""
    rows, Phi, maps, lo, hi = final_maps(task, box)
    V = np.array([float(m.b[0]) for m in task.modes])
    return tuple(tuple(first_boxes(box, maps[k], V)) for k in range(task.steps))


def hull_zbox(boxes) -> ZBox:
    """The smallest z-box holding every box of ``boxes`` (its states: the hull of theirs)."""
    boxes = list(boxes)
    return ZBox(boxes[0].prev, np.min([b.lo for b in boxes], axis=0), np.max([b.hi for b in boxes], axis=0),
                hull_box([b.x for b in boxes]))


def hull_box(boxes) -> StateBox:
    """The smallest box holding every box of ``boxes`` (the range a number format must hold)."""
    boxes = list(boxes)
    lo = np.min([b.lo for b in boxes], axis=0)
    hi = np.max([b.hi for b in boxes], axis=0)
    return replace(boxes[0], lo=lo, hi=hi)


def reference_tables(task: SwitchedTask, tube, ks, kind: str = "receding") -> tuple[dict, tuple]:
    """The exact reference of the exactness check: for each step k in ``ks`` (over the
    hull of the boxes ``tube[k]`` of the law's tube) and previous mode, every candidate of steps 1-2 (no
    dominance, no reduction, no rounding margin), in cost order, with its closings. The
    cheapest one feasible at x among those the charges left allow
    (:meth:`Table.within`) is the optimum of the remaining-horizon task (every sequence
    feasible somewhere in the box is among them)."""
    check_supported(task, tube[0][0].x)
    count = ChargeCount.of(task, kind)
    out, maps = {}, ()
    for k in ks:
        rows, maps, lo_w, hi_w, V, E, tails = candidate_tails(task, {k: hull_zbox(tube[k])}, count=count)
        tk = tails[k]
        for p in range(len(V)):
            cost = E[p, tk.first] + tk.cost
            charges = count.CH[p, tk.first] + tk.charges
            idx = np.flatnonzero(np.isfinite(cost))
            order = idx[np.lexsort(tuple(tk.plans[idx].T[::-1]) + (cost[idx],))]
            out[(k, p)] = Table(k, p, lo_w - tk.offset[order], hi_w - tk.offset[order], cost[order],
                                tk.plans[order], charges[order])
    return out, tuple(maps)

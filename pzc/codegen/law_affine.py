"""The on-board law for circuits with a continuous node state (thesis Case 2).

Why a small table is still an exact law. Each mode m maps the node voltages affinely,
c(k) = A_m c(k-1) + b_m (eqs 3.16-3.18), so for a fixed remaining sequence sigma of
n = N - k steps every c(k + i) is affine in the node voltages c = c(k-1) the law reads at
step k, and so are

- the final signals (eq 2.7): s(N) = M_k x_p + G_sigma c + o_sigma, with M_k = S A^n on
  the plant state x_p shared by every sequence of the step, and (G_sigma, o_sigma) the
  sequence's own node coefficients and offset;
- the energy (eq 3.21 with the energy terms of chapter 3, :meth:`SwitchedTask.step_energy`):
  q0 + q·c for the drawn convention (C·Vs·(Vs - u)), plus c'Qc for the quadratic one
  (C·(Vs² - u²), eq 3.12), each step's node voltage being affine in c.

A candidate is feasible at x when lower <= M_k x_p + G c <= upper row by row (a polytope
in x); the exact optimum at x is the cheapest feasible candidate, now with a cost that
depends on x. The law stores, per step k, the candidates with (G, lower, upper, q0, q,
Q) and a lower bound of their cost over the box, in the order of that bound, and at run
time keeps the cheapest feasible one, stopping once the bound reaches the best found.

Which sequences are stored (each keeps exactness):

1. Generation, exact. Tails are built backwards from the last step, each as the affine
   functions above of the node voltages entering its first step. The node voltages
   reachable j steps after a state of the box lie in an interval hull (the box's node
   ranges pushed through every mode by interval arithmetic), so a tail's contribution to
   the final signals, and every prefix's, has an exact-or-wider interval; a tail whose
   interval misses the offsets some start step k <= j needs is dropped (as in Case 1).
2. Merging, exact. Tails whose affine functions (G, o and the cost coefficients) agree to
   far below the acceptance tolerance are the same function of (x, c): any prefix makes
   them feasible at the same states at the same cost, so one is kept (many mode
   sequences coincide: a drain after a drain, a hold of a node at 0 V, ...).
3. Box test, exact: a candidate whose polytope misses the box is never chosen (with two
   final rows the separating axis test of the box's image, else one LP each).
4. Dominance, exact: a candidate with the same node coefficients G as an earlier one, a
   window inside that one's and a cost no lower anywhere in the box (its cost minus the
   other's, bounded below over the box by interval arithmetic, is >= 0) is never needed.

5. Cells, exact (:func:`partition`). Per decision step, the space of y = (z0, c), z0 =
   M_k x_p the plant part of the final rows (each window is a rectangle in z0 for fixed
   node voltages c), is split into cells by a KD tree (a cut of one entry of y, where
   the fuller half keeps the fewest candidates). A cell Q keeps only the candidates
   that can be the optimum somewhere in it: z's image of Q (a zonotope) must meet the
   candidate's window (per row, and with two final rows also by the separating axis
   test, both exact), and no candidate j whose window holds the whole image (so j is
   feasible at every point of Q) may cost no more than it at every node voltage of Q
   (the cost difference's least value over Q, exact for the affine energy, >= 0; of two
   equal ones the first stays). A cell whose z0 range no plant state of the box reaches
   keeps none. A candidate kept by no cell is the optimum nowhere and is not stored. The
   C law finds the cell of y with a few compares, then scans the cell's candidates in
   the order of their least cost over the cell and stops when that bound reaches the
   best cost found, so the scan is short where the box-wide bound was too loose. The
   cells are tested slightly enlarged (:func:`cell_space`), so a state that the C
   rounding routes to the neighbouring cell is still inside the cell its list is for.

The mode graph must let every mode follow every mode with equal edge constants, so
neither legality nor cost depends on the mode applied before (the C interface passes
x only); other tasks are refused with a message.

A charge limit (`limit charges K`, eq 3.21; :mod:`pzc.codegen.charges`): x carries the
closings still allowed (``charges.left``) and whether the previous step was in a charge
mode (``charges.closed``: whether a first step in a charge mode closes the switch anew
depends on it, and nothing else in x says it). Each tail counts the closings inside it,
each candidate its total after a step out of and in a charge mode; the law skips a
candidate needing more than are left. The merging keeps, per affine function and
closings of entering the first mode, the tail with the fewest closings inside (then the
first in plan order); the
dominance of step 4 and the cells of step 5 drop a candidate only for one allowed
wherever it is (:meth:`pzc.codegen.charges.ChargeCount.level_of`, after either kind of
previous step). A cell's stored fallback (no feasible sequence) ignores the limit.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from pzc.codegen.charges import ChargeCount
from pzc.codegen.family import StateBox
from pzc.codegen.law import final_maps, too_many_candidates, z_range
from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError
from pzc.solvers.exact import final_tolerance
from pzc.task.switched import Objective, SwitchedTask

#: tails kept at once during the backward generation (refused beyond)
MAX_TAILS = 2 ** 20
#: a cell is split further while it keeps more candidates than this (step 5)
CELL_MEMBERS = 8
#: and while it is at most this deep in its step's tree, with at most CELL_LEAVES leaves
CELL_DEPTH = 12
CELL_LEAVES = 16
#: the cells' tests run on the cell widened by this share of the box's width per entry
#: (plus the float32 rounding of the entry), so rounding in the C cell search is covered
CELL_SLACK = 1e-6
#: where a cell may be split along an entry (shares of its width); the split that
#: leaves the fewest candidates in the fuller half is taken
SPLIT_AT = (0.25, 0.5, 0.75)


@dataclass
class AffineTails:
    """Tails from one step as functions of the node voltages c entering it: final
    contribution G c + off, cost q0 + ql·c + c'Qc."""

    G: np.ndarray  # (P, R, nc)
    off: np.ndarray  # (P, R)
    q0: np.ndarray  # (P,)
    ql: np.ndarray  # (P, nc)
    Q: np.ndarray  # (P, nc, nc)
    plans: np.ndarray  # (P, len)
    charges: np.ndarray  # (P,) closings of the edges inside the tail (0 without a limit)

    def __len__(self) -> int:
        return int(self.q0.shape[0])

    def take(self, idx) -> "AffineTails":
        return AffineTails(self.G[idx], self.off[idx], self.q0[idx], self.ql[idx], self.Q[idx],
                           self.plans[idx], self.charges[idx])

    @staticmethod
    def concat(parts) -> "AffineTails":
        return AffineTails(*(np.concatenate([getattr(p, f) for p in parts])
                             for f in ("G", "off", "q0", "ql", "Q", "plans", "charges")))

    def cost(self, c: np.ndarray) -> np.ndarray:
        """(points, P) cost at node voltages c (points, nc)."""
        return _cost(self, c)


def _cost(t, c: np.ndarray) -> np.ndarray:
    """(points, candidates) q0 + ql·c + c'Qc at node voltages c (points, nc); the
    quadratic term only where some Q is nonzero (the drawn energy has none)."""
    out = t.q0[None, :] + c @ t.ql.T
    if np.any(t.Q):
        out = out + np.einsum("pi,cij,pj->pc", c, t.Q, c)
    return out


@dataclass(frozen=True)
class AffineTable:
    """The candidates of step k in the order of ``bound`` (their least cost over the box):
    candidate i holds at x when lower[i] <= M_k x_p + G[i] c <= upper[i]."""

    k: int
    G: np.ndarray  # (C, R, nc)
    lower: np.ndarray  # (C, R)
    upper: np.ndarray  # (C, R)
    q0: np.ndarray
    ql: np.ndarray
    Q: np.ndarray
    bound: np.ndarray  # (C,)
    plans: np.ndarray  # (C, N - k)
    #: (C, 2) closings after a previous step out of / in a charge mode (0 without a limit)
    charges: np.ndarray

    def __len__(self) -> int:
        return int(self.q0.shape[0])

    def take(self, idx) -> "AffineTable":
        idx = np.asarray(idx, int)
        return replace(self, G=self.G[idx], lower=self.lower[idx], upper=self.upper[idx],
                       q0=self.q0[idx], ql=self.ql[idx], Q=self.Q[idx], bound=self.bound[idx],
                       plans=self.plans[idx], charges=self.charges[idx])

    def cost(self, c: np.ndarray) -> np.ndarray:
        return _cost(self, c)


@dataclass(frozen=True)
class AffineLaw:
    """Everything the C emitter and the exactness check need (Case 2)."""

    task: str
    kind: str
    box: StateBox
    actions: tuple[str, ...]
    rows: tuple[str, ...]
    M: tuple[np.ndarray, ...]  # per step: (R, nx), zero on the node columns
    tables: dict  # k -> AffineTable
    steps: int
    quadratic: bool
    exact: bool = True
    stats: dict = field(default_factory=dict)
    affine: bool = True
    cells: dict = field(default_factory=dict)  # k -> Cells (step 5)
    #: per step, every candidate of steps 1-2 (the exact reference of the check,
    #: :func:`reference_tables`), kept from the generation so the check need not redo it
    reference: dict = field(default_factory=dict, repr=False, compare=False)
    #: the charge limit's count (pzc.codegen.charges): x's entries after the box's
    charges: Optional[ChargeCount] = None

    @property
    def state_names(self) -> tuple[str, ...]:
        """``pzc_state_names``: the box's entries, then the charge limit's."""
        return self.box.names + (self.charges.names if self.charges else ())

    @property
    def sequences(self) -> int:
        return int(sum(len(t) for t in self.tables.values()))

    def feasible(self, k: int, x: np.ndarray) -> np.ndarray:
        """Which candidates of step k hold at x and are allowed by its charges left."""
        t, n = self.tables[k], self.box.size
        z = self.M[k] @ x[:n] + t.G @ x[self.box.plant:n]
        ok = np.all((t.lower <= z) & (z <= t.upper), axis=1)
        return ok & self.charges.allowed(t.charges, x, n)[0] if self.charges and self.charges.names else ok

    def decide(self, k: int, x: np.ndarray) -> tuple[int, Optional[np.ndarray]]:
        """(action, plan) as the C law decides in double: the cell of x, its candidates in
        the order of their bound, the cheapest feasible one; (-1, None) without one."""
        t = self.tables.get(k)
        if t is None or not len(t):
            return -1, None
        cells = self.cells[k]
        n = self.box.size
        members, bounds = cells.members_at(np.concatenate([self.M[k] @ x[:n], x[self.box.plant:n]]))
        ok = self.feasible(k, x)
        cost = t.cost(x[None, self.box.plant:n])[0]
        best, best_cost = -1, 1e30
        for i, b in zip(members, bounds):
            if b >= best_cost:
                break
            if ok[i] and cost[i] < best_cost:
                best, best_cost = int(i), cost[i]
        if best < 0:
            return -1, None
        return int(t.plans[best, 0]), t.plans[best]


@dataclass(frozen=True)
class Cells:
    """Step 5 for one decision step: a KD tree over y = (z0, c) (:func:`cell_space`).
    Node n splits at y[dim[n]] <= value[n] (child[n, 0]) or > (child[n, 1]); at a leaf dim[n] = -1 and
    child[n, 0] is the leaf's number. Leaf l keeps members[start[l]:start[l+1]]
    (candidate indices of the step's table) in the order of ``bound`` (each one's least
    cost over the cell), and ``fallback[l]``, the candidate of least largest violation at
    the cell's centre (the law's answer without a feasible one when the leaf keeps none)."""

    dim: np.ndarray
    value: np.ndarray
    child: np.ndarray  # (nodes, 2)
    start: np.ndarray  # (leaves + 1,)
    members: np.ndarray
    bound: np.ndarray
    fallback: np.ndarray  # (leaves,)

    @property
    def leaves(self) -> int:
        return int(self.fallback.size)

    def leaf_of(self, y: np.ndarray) -> int:
        n = 0
        while self.dim[n] >= 0:
            n = int(self.child[n, int(y[self.dim[n]] > self.value[n])])
        return int(self.child[n, 0])

    def members_at(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        leaf = self.leaf_of(y)
        sl = slice(int(self.start[leaf]), int(self.start[leaf + 1]))
        return self.members[sl], self.bound[sl]

    def renumbered(self, new_index: np.ndarray) -> "Cells":
        """The same cells over a table whose candidate i is now ``new_index[i]``."""
        return replace(self, members=new_index[self.members], fallback=new_index[self.fallback])


def _refuse(message: str, help: str = "") -> PzcError:
    return PzcError(Diagnostic(Code.UNSUPPORTED, message, expected="a task on an unguarded mode circuit "
                               "minimising energy", help=help))


def check_supported(task: SwitchedTask, box: StateBox) -> None:
    """Refuse (E-unsupported) what the Case-2 law does not take, with the reason."""
    if task.charge_limit is not None:
        count = ChargeCount.of(task, "receding", closed_entry=True)
        for a, b, d in task.edges():
            if int(d["charges"]) != int(count.first_step(task.is_charge(a))[b]):
                raise _refuse(f"task '{task.name}' limits the chargings, and whether entering mode "
                              f"'{task.mode_names[b]}' closes the supply depends on more than whether the "
                              "mode before is a charge mode: the law's input x does not carry it",
                              "edges that count a closing when they enter a charge mode from another kind")
    if task.objective is not Objective.ENERGY:
        raise _refuse(f"task '{task.name}' {task.sense}s {task.objective.value}: the law for a circuit "
                      "with a continuous state stores sequences with an energy cost",
                      "use `minimize energy`")
    M = len(task.modes)
    table = {(a, b): d for a, b, d in task.edges()}
    for b in range(M):
        consts = {table[(a, b)]["energy_J"] for a in range(M) if (a, b) in table}
        if len(table) != M * M or len(consts) > 1:
            raise _refuse(f"task '{task.name}': the mode applied before changes which modes may follow "
                          "or what they cost, and the law's input x does not carry it",
                          "a mode circuit in which any mode may follow any mode")
    if any(m.G.size for m in task.modes):
        raise _refuse(f"task '{task.name}' has guarded modes: the law for a circuit with a continuous "
                      "state takes unguarded modes", "drop the mode guards")


# ------------------------------------------------------------------------ pieces
def node_hulls(task: SwitchedTask, box: StateBox, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of shape (steps + 1, nc): interval hulls of the node voltages d steps after
    a state of the box (d = 0: the box's node ranges), over every mode sequence."""
    lo, hi = [box.lo[box.plant:].copy()], [box.hi[box.plant:].copy()]
    for _ in range(steps):
        los, his = [], []
        for m in task.modes:
            a, b = m.A * lo[-1][None, :], m.A * hi[-1][None, :]
            los.append(np.minimum(a, b).sum(axis=1) + m.b)
            his.append(np.maximum(a, b).sum(axis=1) + m.b)
        lo.append(np.min(los, axis=0))
        hi.append(np.max(his, axis=0))
    return np.array(lo), np.array(hi)


def _interval(G: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact range of G c (G: (..., nc)) over the box lo <= c <= hi."""
    a, b = G * lo, G * hi
    return np.minimum(a, b).sum(axis=-1), np.maximum(a, b).sum(axis=-1)


def step_cost_terms(task: SwitchedTask, a: int) -> tuple[float, np.ndarray, np.ndarray]:
    """(q0, q, Q) of the energy of a step in mode a entered from node voltages c
    (:meth:`SwitchedTask.step_energy`: edge constant + W_a · terms(c) + hold, eq 3.12/3.13)."""
    W = task.energy_weights()[a]
    const = next(d["energy_J"] for x, b, d in task.edges() if b == a) + task.modes[a].hold_J
    vs = task.supply
    if task.energy_convention == "quadratic":
        return const + vs ** 2 * W.sum(), np.zeros_like(W), -np.diag(W)
    return const + vs * W.sum(), -W, np.zeros((W.size, W.size))


def prepend(tails: AffineTails, task: SwitchedTask, a: int, phi_j: np.ndarray, node: int,
            CH: np.ndarray) -> AffineTails:
    """Tails with mode a put in front (at step j, whose final-signal weight is phi_j):
    c(j) = A_a c + b_a substituted into the tails' functions of c(j); their closings
    grow by the edge from a into their first mode (``CH``, :class:`ChargeCount`)."""
    m = task.modes[a]
    A, b = m.A, m.b
    G = phi_j[None, :, None] * A[node][None, None, :] + tails.G @ A
    off = phi_j[None, :] * b[node] + tails.G @ b + tails.off
    s0, sl, sQ = step_cost_terms(task, a)
    inner = CH[a, tails.plans[:, 0]] + tails.charges if tails.plans.shape[1] else tails.charges
    q0 = s0 + tails.q0 + tails.ql @ b + np.einsum("i,pij,j->p", b, tails.Q, b)
    ql = sl[None, :] + tails.ql @ A + 2 * np.einsum("i,pij,jk->pk", b, tails.Q, A)
    Q = sQ[None] + np.einsum("ji,pjk,kl->pil", A, tails.Q, A)
    plans = np.concatenate([np.full((len(tails), 1), a, np.int16), tails.plans], axis=1)
    return AffineTails(G, off, q0, ql, Q, plans, inner)


def merge_equal(tails: AffineTails, quanta: tuple, entering=None) -> AffineTails:
    """Step 2: one tail per affine function (rounded to ``quanta``), the first in plan
    order; under a charge limit one per function and closings of entering the first
    mode (``entering``: (M, 2) per mode, from a mode out of / in a charge mode), the one
    with the fewest closings inside (a prefix then needs no more closings with it)."""
    if len(tails) < 2:
        return tails
    qG, qo, qc = quanta
    key = np.column_stack([np.round(tails.G.reshape(len(tails), -1) / qG), np.round(tails.off / qo),
                           np.round(tails.q0 / qc)[:, None], np.round(tails.ql / qc),
                           np.round(tails.Q.reshape(len(tails), -1) / qc)])
    if entering is not None:
        key = np.column_stack([key, entering[tails.plans[:, 0]].astype(float)])
    order = np.lexsort(tuple(tails.plans.T[::-1]) + (tails.charges,) + tuple(key.T[::-1]))
    k = key[order]
    first = np.ones(len(order), bool)
    first[1:] = np.any(k[1:] != k[:-1], axis=1)
    return tails.take(np.sort(order[first]))


def generate(task: SwitchedTask, box: StateBox, count: ChargeCount, progress=None, max_tails: int = MAX_TAILS):
    """Steps 1-2: {k: AffineTails} for every start step, plus (rows, maps, lo_w, hi_w);
    a tail needing more closings than the law ever has left is dropped."""
    rows, Phi, maps, lo, hi = final_maps(task, box)
    node = task.actuators[0].node
    nc, R, N = task.n_nodes, Phi.shape[0], task.steps
    vmax = max(float(np.max(np.abs(np.concatenate([box.lo[box.plant:], box.hi[box.plant:]])))),
               task.supply, 1e-12)
    tol = final_tolerance(lo, hi, np.abs(Phi).sum(axis=1) * vmax)
    lo_w, hi_w = lo - tol, hi + tol
    width = hi_w - lo_w
    energy_scale = float(np.max(task.capacitances)) * task.supply ** 2
    quanta = (1e-6 * width[None, :, None] / vmax, 1e-6 * width, 1e-12 * energy_scale)
    quanta = (np.broadcast_to(quanta[0], (1, R, nc)).reshape(1, -1), quanta[1][None, :], quanta[2])
    hl, hh = node_hulls(task, box, N)
    need = [(lo_w - z_range(maps[k], box)[1], hi_w - z_range(maps[k], box)[0]) for k in range(N)]
    out = {}
    tails = AffineTails(np.zeros((1, R, nc)), np.zeros((1, R)), np.zeros(1), np.zeros((1, nc)),
                        np.zeros((1, nc, nc)), np.zeros((1, 0), np.int16), np.zeros(1, np.int64))
    entering = np.column_stack([count.first_step(False), count.first_step(True)]) if count.names else None
    for j in range(N - 1, -1, -1):
        tails = AffineTails.concat([prepend(tails, task, a, Phi[:, j], node, count.CH)
                                    for a in range(len(task.modes))])
        legal = tails.charges <= count.budgets[-1]
        keep = np.zeros(len(tails), bool)
        for k in range(j + 1):  # start k: c(j-1) in the hull j-k steps after the box
            pre_lo = np.zeros(R)
            pre_hi = np.zeros(R)
            for i in range(k, j):  # u(i) in the hull i-k+1 steps after the box
                a_, b_ = Phi[:, i] * hl[i - k + 1, node], Phi[:, i] * hh[i - k + 1, node]
                pre_lo += np.minimum(a_, b_)
                pre_hi += np.maximum(a_, b_)
            glo, ghi = _interval(tails.G, hl[j - k], hh[j - k])
            keep |= np.all((tails.off + ghi + pre_hi >= need[k][0]) & (tails.off + glo + pre_lo <= need[k][1]),
                           axis=1)
        tails = merge_equal(tails.take(np.flatnonzero(keep & legal)), quanta, entering)
        if len(tails) > max_tails:
            raise too_many_candidates(task, len(tails), j, max_tails, "meet the final box")
        out[j] = tails
        if progress:
            progress(N - j, N)
    return out, rows, maps, lo_w, hi_w


# -------------------------------------------------------------------------- tables
def cost_range(t: AffineTable | AffineTails, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(C,) lower and upper bounds of each candidate's cost over the node ranges
    lo <= c <= hi (interval arithmetic: exact for the affine part, the quadratic part
    bounded term by term)."""
    lin_lo, lin_hi = _interval(t.ql, lo, hi)
    products = [lo[:, None] * lo[None, :], lo[:, None] * hi[None, :],
                hi[:, None] * lo[None, :], hi[:, None] * hi[None, :]]
    prod_lo, prod_hi = np.minimum.reduce(products), np.maximum.reduce(products)
    sq_lo = np.minimum(t.Q * prod_lo[None], t.Q * prod_hi[None]).sum(axis=(1, 2))
    sq_hi = np.maximum(t.Q * prod_lo[None], t.Q * prod_hi[None]).sum(axis=(1, 2))
    return t.q0 + lin_lo + sq_lo, t.q0 + lin_hi + sq_hi


def cost_lower_bound(t: AffineTable | AffineTails, box: StateBox) -> np.ndarray:
    """(C,) a lower bound of each candidate's cost over the box's node ranges."""
    return cost_range(t, box.lo[box.plant:], box.hi[box.plant:])[0]


def table_of(k: int, tails: AffineTails, maps, lo_w, hi_w, box: StateBox, count: ChargeCount) -> AffineTable:
    """The candidates of step k in the order of their cost bound (then plan), after the
    exact interval screen over the box, with their closings after a step out of and in
    a charge mode (those needing more than the law ever has left after both go)."""
    zmin, zmax = z_range(maps[k], box)
    glo, ghi = _interval(tails.G, box.lo[box.plant:], box.hi[box.plant:])
    lower, upper = lo_w - tails.off, hi_w - tails.off
    first = tails.plans[:, 0]
    charges = np.column_stack([count.first_step(False)[first], count.first_step(True)[first]]) + tails.charges[:, None]
    live = np.flatnonzero(np.all((upper >= zmin + glo) & (lower <= zmax + ghi), axis=1)
                          & (charges.min(axis=1) <= count.budgets[-1]))
    t = tails.take(live)
    bound = cost_lower_bound(t, box)
    order = np.lexsort(tuple(t.plans.T[::-1]) + (bound,))
    t = t.take(order)
    return AffineTable(k, t.G, lower[live][order], upper[live][order], t.q0, t.ql, t.Q, bound[order],
                       t.plans, charges[live][order])


def meets_box(t: AffineTable, Mk, box: StateBox) -> np.ndarray:
    """Step 3: (C,) does candidate i's polytope meet the box? With two final rows the
    image of the box under x -> M_k x_p + G_i c is a zonotope in the plane and the
    window a rectangle, so the separating axis test (:func:`_zonotope_misses`, after the
    per-row interval test) decides it exactly, vectorised; otherwise one LP each (HiGHS)."""
    P = box.plant
    if not len(t):
        return np.zeros(0, bool)
    A = np.concatenate([np.broadcast_to(Mk[None, :, :P], (len(t), Mk.shape[0], P)), t.G], axis=2)
    half, mid = (box.hi - box.lo) / 2, (box.hi + box.lo) / 2
    z_lo, z_hi = _interval(A, box.lo[None, None, :], box.hi[None, None, :])
    ok = np.all((z_hi >= t.lower) & (z_lo <= t.upper), axis=1)
    if Mk.shape[0] == 2:
        return ok & ~_zonotope_misses(A * half[None, None, :], A @ mid, t.lower, t.upper)
    from scipy.optimize import linprog

    bounds = list(zip(box.lo, box.hi))
    for i in np.flatnonzero(ok):
        res = linprog(np.zeros(box.size), A_ub=np.vstack([A[i], -A[i]]),
                      b_ub=np.concatenate([t.upper[i], -t.lower[i]]), bounds=bounds, method="highs")
        ok[i] = res.status == 0
    return ok


def undominated(t: AffineTable, box: StateBox, level: Optional[np.ndarray] = None) -> np.ndarray:
    """Step 4: (C,) mask of the candidates no other one dominates: same node coefficients
    G, a window holding this one's, a cost no higher anywhere in the box (the cost
    difference's lower bound over the box >= 0) and, under a charge limit, allowed
    wherever this one is (``level`` (C, 2), :func:`charge_levels`); of two equal ones
    the first stays."""
    keep = np.ones(len(t), bool)
    if not len(t):
        return keep
    level = np.zeros((len(t), 2)) if level is None else level
    key = np.round(t.G.reshape(len(t), -1), 12)
    groups: dict = {}
    for i in range(len(t)):
        groups.setdefault(key[i].tobytes(), []).append(i)
    for members in groups.values():
        for i in members:
            for j in members:
                if j == i or not keep[j]:
                    continue
                if not (np.all(t.lower[j] <= t.lower[i]) and np.all(t.upper[i] <= t.upper[j])
                        and np.all(level[j] <= level[i])):
                    continue
                diff = AffineTable(t.k, t.G[[i]], t.lower[[i]], t.upper[[i]], t.q0[[i]] - t.q0[[j]],
                                   t.ql[[i]] - t.ql[[j]], t.Q[[i]] - t.Q[[j]], t.bound[[i]], t.plans[[i]],
                                   t.charges[[i]])
                gap = cost_lower_bound(diff, box)[0]
                if gap > 0 or (gap >= 0 and j < i):
                    keep[i] = False
                    break
    return keep


def best_at(t: AffineTable, Mk, box: StateBox, x: np.ndarray, block: int = 256,
            count: Optional[ChargeCount] = None) -> tuple[np.ndarray, np.ndarray]:
    """(index, cost) per point x (P, nx) of the cheapest feasible candidate (among those
    its charges left allow, when x carries ``count``'s entries); -1, inf for none."""
    idx = np.full(x.shape[0], -1)
    cost = np.full(x.shape[0], np.inf)
    if not len(t):
        return idx, cost
    for s in range(0, x.shape[0], block):
        xx, n = x[s:s + block], box.size
        C, R, nc = t.G.shape
        z = (xx[:, :n] @ Mk.T)[:, None, :] + (xx[:, box.plant:n] @ t.G.reshape(C * R, nc).T).reshape(-1, C, R)
        ok = np.all((t.lower[None] <= z) & (z <= t.upper[None]), axis=2)
        if count is not None:
            ok &= count.allowed(t.charges, xx, n)
        c = np.where(ok, t.cost(xx[:, box.plant:n]), np.inf)
        i = np.argmin(c, axis=1)
        best = c[np.arange(len(i)), i]
        idx[s:s + block] = np.where(np.isfinite(best), i, -1)
        cost[s:s + block] = best
    return idx, cost


def reduce_sampled(t: AffineTable, Mk, box: StateBox, rng, samples: int, rounds: int,
                   count: Optional[ChargeCount] = None) -> np.ndarray:
    """The measured reduction (as step 4 of :mod:`pzc.codegen.law`): the candidates that
    are the cheapest feasible at a sample point of the box (corners, random points, then
    the misses of fresh points; with the charge limit's entries of ``count``). Exactness
    is then measured, not proved."""
    count = count or ChargeCount.none()
    corners = box.corners()
    pts = count.extend(np.vstack([corners, box.sample(samples, rng)]), len(corners), rng)[0]
    chosen = set(best_at(t, Mk, box, pts, count=count)[0].tolist()) - {-1}
    for _ in range(rounds):
        pts = count.extend(box.sample(samples, rng), 0, rng)[0]
        want, want_cost = best_at(t, Mk, box, pts, count=count)
        got_cost = best_at(t.take(sorted(chosen)), Mk, box, pts, count=count)[1]
        miss = set(want[got_cost > want_cost * (1 + 1e-12) + 1e-300].tolist()) - {-1}
        if not miss:
            break
        chosen |= miss
    return np.array(sorted(chosen), int)


def _zonotope_misses(Z, centre, lower, upper) -> np.ndarray:
    """(C,) for two final rows: does the image of the cell, the zonotope centre + Z t
    (Z: (C, 2, nx) generators, t in [-1, 1]^nx), miss the window [lower, upper] (a
    rectangle)? Two convex polygons are disjoint exactly when the normal of one of their
    edges separates them (the separating axis theorem); the rectangle's own normals are
    the per-row interval test, so this checks the zonotope's: one per generator."""
    miss = np.zeros(Z.shape[0], bool)
    corners = np.stack([np.stack([lower[:, 0], lower[:, 1]], -1), np.stack([lower[:, 0], upper[:, 1]], -1),
                        np.stack([upper[:, 0], lower[:, 1]], -1), np.stack([upper[:, 0], upper[:, 1]], -1)], 1)
    for d in range(Z.shape[2]):
        n = np.stack([-Z[:, 1, d], Z[:, 0, d]], -1)  # (C, 2) normal of generator d
        if not np.any(n):
            continue
        c = np.einsum("cr,cr->c", n, centre)
        r = np.abs(np.einsum("cr,crd->cd", n, Z)).sum(axis=1)
        w = np.einsum("cr,ckr->ck", n, corners)
        miss |= (c + r < w.min(axis=1)) | (c - r > w.max(axis=1))
    return miss


def _cell_candidates(t: AffineTable, Mk, P: int, lo: np.ndarray, hi: np.ndarray,
                     idx: np.ndarray, level: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """Step 5 on one cell [lo, hi] (already widened): of the candidates ``idx``, those
    that can be the optimum somewhere in it, in the order of their least cost over it
    (then index), and those least costs. A candidate goes when z's image of the cell
    misses its window (per row, and for two rows also by the zonotope's own edges,
    :func:`_zonotope_misses`: both exact), or when a candidate j whose window holds the
    whole image costs no more than it at every node voltage of the cell (the cost
    difference's least value over the cell, exact for the affine energy, >= 0; j is
    feasible wherever it is, so j is never worse; of two equal ones the first stays),
    and, under a charge limit, j is allowed wherever it is (``level`` (C, 2) of the
    whole table, :func:`charge_levels`)."""
    if not idx.size:
        return idx, np.zeros(0)
    lv = np.zeros((idx.size, 2)) if level is None else level[idx]
    zp_lo, zp_hi = _interval(Mk[:, :P], lo[:P], hi[:P])
    g_lo, g_hi = _interval(t.G[idx], lo[P:], hi[P:])
    z_lo, z_hi = zp_lo[None, :] + g_lo, zp_hi[None, :] + g_hi
    low, up = t.lower[idx], t.upper[idx]
    meets = np.all((z_hi >= low) & (z_lo <= up), axis=1)
    if Mk.shape[0] == 2 and meets.any():
        half, mid = (hi - lo) / 2, (hi + lo) / 2
        A = np.concatenate([np.broadcast_to(Mk[None, :, :P], (idx.size, 2, P)), t.G[idx]], axis=2)
        meets &= ~_zonotope_misses(A * half[None, None, :], A @ mid, low, up)
    covers = np.flatnonzero(meets & np.all((z_lo >= low) & (z_hi <= up), axis=1))
    sub = t.take(idx)
    c_lo, _ = cost_range(sub, lo[P:], hi[P:])
    keep = meets.copy()
    for j in covers:
        if not keep[j]:
            continue
        diff = replace(sub, q0=sub.q0 - sub.q0[j], ql=sub.ql - sub.ql[j], Q=sub.Q - sub.Q[j])
        gap = cost_range(diff, lo[P:], hi[P:])[0]
        worse = ((gap > 0) | ((gap >= 0) & (np.arange(idx.size) > j))) & np.all(lv[j] <= lv, axis=1)
        worse[j] = False
        keep &= ~worse
    order = np.flatnonzero(keep)
    order = order[np.lexsort((idx[order], c_lo[order]))]
    return idx[order], c_lo[order]


def _least_violation(t: AffineTable, Mk, P: int, x: np.ndarray) -> int:
    """The candidate with the least largest violation of a final line (in units of its
    half width) at x: the C law's fallback there."""
    z = Mk[:, :P] @ x[:P] + t.G @ x[P:]
    half = np.maximum((t.upper - t.lower) / 2, 1e-300)
    v = np.maximum(np.maximum(t.lower - z, z - t.upper), 0) / half
    return int(np.argmin(v.max(axis=1)))


def cell_space(Mk, box: StateBox) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The coordinates the cells of step k split: y = (z0, c), z0 = M_k x_p the plant
    part of the final rows (which every candidate's window is a rectangle in, for fixed
    node voltages) and c the node voltages. (lo, hi) of y over the box (z0's exact
    range) and the slack the cells' tests widen a cell by: CELL_SLACK of the width plus
    the float32 rounding of y as the C law computes it (z0: P products and sums)."""
    P = box.plant
    z_lo, z_hi = z_range(Mk, box)
    lo = np.concatenate([z_lo, box.lo[P:]])
    hi = np.concatenate([z_hi, box.hi[P:]])
    amax = np.maximum(np.abs(box.lo), np.abs(box.hi))
    rounding = np.concatenate([4 * (P + 3) * 2.0 ** -24 * (np.abs(Mk[:, :P]) @ amax[:P]),
                               4 * 2.0 ** -24 * amax[P:]])
    return lo, hi, CELL_SLACK * (hi - lo) + rounding


def partition(t: AffineTable, Mk, box: StateBox, members: Optional[int] = None,
              depth: Optional[int] = None, leaves: Optional[int] = None,
              level: Optional[np.ndarray] = None) -> Cells:
    """Step 5: the KD cells of one step's table over y = (z0, c) (:func:`cell_space`;
    see the module docstring). A cell is split while it keeps more than ``members``
    candidates, is less than ``depth`` deep and the tree has fewer than ``leaves``
    leaves (the most crowded cell first), along the entry and at the share of its width
    (:data:`SPLIT_AT`) whose fuller half keeps the fewest candidates. A cell whose z0 range no plant state of the box reaches keeps
    none (for two final rows, by the separating axis test of the box's image).
    ``level``: the candidates' charge levels (:func:`charge_levels`), None without a limit."""
    import heapq
    import itertools

    members = CELL_MEMBERS if members is None else members
    depth = CELL_DEPTH if depth is None else depth
    leaves = CELL_LEAVES if leaves is None else leaves
    P, R = box.plant, Mk.shape[0]
    y_lo, y_hi, slack = cell_space(Mk, box)
    eye = np.eye(R)
    gen = Mk[None, :, :P] * ((box.hi[:P] - box.lo[:P]) / 2)[None, None, :]
    centre = Mk[:, :P] @ ((box.hi[:P] + box.lo[:P]) / 2)

    def kept(lo, hi, idx):
        lo, hi = lo - slack, hi + slack
        if R == 2 and _zonotope_misses(gen, centre[None], lo[None, :R], hi[None, :R])[0]:
            return idx[:0], np.zeros(0)
        return _cell_candidates(t, eye, R, lo, hi, idx, level)

    root = kept(y_lo, y_hi, np.arange(len(t)))
    nodes = [[-1, 0.0, -1, -1]]  # dim, value, child0, child1
    open_cells = {0: (y_lo.copy(), y_hi.copy(), root, 0)}
    heap = [(-len(root[0]), 0)]
    n_leaves = 1
    while heap and n_leaves < leaves:
        neg, n = heapq.heappop(heap)
        lo, hi, (idx, _), d = open_cells[n]
        if -neg <= members or d >= depth:
            continue
        best = None
        for dim, share in itertools.product(range(lo.size), SPLIT_AT):
            if hi[dim] <= lo[dim]:
                continue
            mid = lo[dim] + share * (hi[dim] - lo[dim])
            hi_a, lo_b = hi.copy(), lo.copy()
            hi_a[dim], lo_b[dim] = mid, mid
            a, b = kept(lo, hi_a, idx), kept(lo_b, hi, idx)
            score = (max(len(a[0]), len(b[0])), len(a[0]) + len(b[0]))
            if best is None or score < best[0]:
                best = (score, dim, mid, (lo, hi_a, a), (lo_b, hi, b))
        if best is None:
            continue
        _, dim, mid, left, right = best
        nodes[n][0:2] = [dim, mid]
        for side, (clo, chi, cand) in enumerate((left, right)):
            m = len(nodes)
            nodes.append([-1, 0.0, -1, -1])
            nodes[n][2 + side] = m
            open_cells[m] = (clo, chi, cand, d + 1)
            heapq.heappush(heap, (-len(cand[0]), m))
        del open_cells[n]
        n_leaves += 1
    start, mem, bnd, fallback = [0], [], [], []
    for leaf, n in enumerate(sorted(open_cells)):
        lo, hi, (idx, lb), _ = open_cells[n]
        nodes[n][2] = leaf
        mem.append(idx)
        bnd.append(lb)
        start.append(start[-1] + len(idx))
        fallback.append(_least_violation(t, eye, R, (lo + hi) / 2))
    arr = np.array(nodes, dtype=object)
    return Cells(np.array(arr[:, 0], int), np.array(arr[:, 1], float),
                 np.array(arr[:, 2:], int), np.array(start, int),
                 np.concatenate(mem).astype(int), np.concatenate(bnd), np.array(fallback, int))


def with_cells(law: "AffineLaw", leaves: Optional[int] = None, progress=None) -> "AffineLaw":
    """Step 5 on every table of ``law`` (at most ``leaves`` cells per step); the
    candidates no cell keeps (as a member or a fallback) are dropped from the tables. A
    candidate no cell needs is the optimum nowhere, so the step can run again with
    fewer leaves on the tables it leaves."""
    tables, cells = {}, {}
    for n, (k, t) in enumerate(law.tables.items()):
        if progress:
            progress(n, len(law.tables))
        if not len(t):
            tables[k] = t
            cells[k] = Cells(np.array([-1]), np.zeros(1), np.zeros((1, 2), int), np.zeros(2, int),
                             np.zeros(0, int), np.zeros(0), np.array([-1]))
            continue
        c = partition(t, law.M[k], law.box, leaves=leaves, level=charge_levels(law, t))
        used = np.union1d(c.members, c.fallback) if len(t) else np.zeros(0, int)
        new_index = np.full(len(t), -1)
        new_index[used] = np.arange(used.size)
        tables[k], cells[k] = t.take(used), c.renumbered(new_index)
    if progress:
        progress(len(law.tables), len(law.tables))
    stats = {**law.stats, "stored": sum(len(t) for t in tables.values()),
             "cells": {int(k): c.leaves for k, c in cells.items()}}
    return replace(law, tables=tables, cells=cells, stats=stats)


def charge_levels(law: "AffineLaw", t: AffineTable) -> Optional[np.ndarray]:
    """(C, 2) per candidate of ``t`` the least charges-left value the law serves that
    allows it after a step out of / in a charge mode (None without a limit): a pruning
    may drop a candidate only for one whose levels are no higher."""
    return law.charges.level_of(t.charges) if law.charges and law.charges.names else None


def rounding_margin(t: AffineTable, Mk, box: StateBox, fmt: str) -> np.ndarray:
    """(C, R) a bound on the rounding of z = M_k x_p + G c in format ``fmt`` over the box
    (as :func:`pzc.codegen.law.rounding_margin`, with each candidate's own G). With unit
    roundoff u, z is nx products of a stored coefficient and an entry of x (each rounded
    once: 3u relative per product) summed in nx - 1 additions, and compared with a stored
    window end (u of its size): at most (3 + nx) u times mag, below the 2 (nx + 3) u mag
    used for float32 (the factor of the level laws); double keeps 4 (nx + 3) u."""
    amax = np.maximum(np.abs(box.lo), np.abs(box.hi))
    mag = (np.abs(Mk) @ amax)[None, :] + np.abs(t.G) @ amax[box.plant:] + np.abs(t.lower)
    if fmt == "double":
        return 4 * (box.size + 3) * 2.0 ** -53 * mag
    return 2 * (box.size + 3) * 2.0 ** -24 * mag


def build_affine_law(task: SwitchedTask, box: StateBox, kind: str = "receding", fmt: str = "double",
                     max_candidates: Optional[int] = None, seed: int = 0, progress=None,
                     samples: int = 3000, rounds: int = 4, cells_progress=None) -> AffineLaw:
    """The Case-2 law of ``task`` over ``box`` (steps 1-4 of the module docstring; above
    ``max_candidates`` screened candidates, the measured reduction instead of 3-4);
    ``progress`` per generated step, ``cells_progress`` per step's cells (step 5)."""
    check_supported(task, box)
    if fmt == "q15":
        raise _refuse("--format q15 is generated for circuits with fixed levels only: a continuous "
                      "circuit state orders the candidates by costs its integer arithmetic does not bound",
                      "use --format double or float32")
    rng = np.random.default_rng(seed)
    count = ChargeCount.of(task, kind, closed_entry=True)
    tails, rows, maps, lo_w, hi_w = generate(task, box, count, progress)
    N = task.steps
    steps = [0] if kind == "open-loop" else list(range(N))
    screened = {k: table_of(k, tails[k], maps, lo_w, hi_w, box, count) for k in steps}
    relevant = sum(len(t) for t in screened.values())
    exact = max_candidates is None or relevant <= max_candidates
    tables = {}
    for k, t in screened.items():
        if exact:
            t = t.take(np.flatnonzero(meets_box(t, maps[k], box)))
            t = t.take(np.flatnonzero(undominated(t, box, count.level_of(t.charges))))
        else:
            t = t.take(reduce_sampled(t, maps[k], box, rng, samples, rounds, count))
        margin = rounding_margin(t, maps[k], box, fmt)
        tables[k] = replace(t, lower=t.lower + margin, upper=t.upper - margin)
    stats = {"relevant": relevant, "stored": sum(len(t) for t in tables.values()),
             "generated": {k: len(v) for k, v in tails.items()}}
    quadratic = bool(any(np.any(t.Q) for t in tables.values()))
    return with_cells(AffineLaw(task.name, kind, box, task.mode_names, tuple(str(r.signal) for r in rows),
                                tuple(maps), tables, N, quadratic, exact, stats, reference=screened,
                                charges=count),
                      progress=cells_progress)


def reduced(law: AffineLaw, seed: int = 0, samples: int = 20000, rounds: int = 8,
            progress=None) -> AffineLaw:
    """The law cut by the measured reduction (exactness then measured, not proved): what
    `pzc codegen` stores when the proved-exact tables exceed --max-bytes;
    ``progress(done, total)`` after each step."""
    rng = np.random.default_rng(seed)
    tables = {}
    for i, (k, t) in enumerate(law.tables.items()):
        tables[k] = t.take(reduce_sampled(t, law.M[k], law.box, rng, samples, rounds, law.charges))
        if progress:
            progress(i + 1, len(law.tables))
    stats = {**law.stats, "stored": sum(len(t) for t in tables.values()), "proved_exact_stored": law.sequences}
    return with_cells(replace(law, tables=tables, exact=False, stats=stats))


def fitted(law: AffineLaw, table_bytes, max_bytes: int, progress=None,
           reduce_progress=None) -> AffineLaw:
    """The law as `pzc codegen` stores it within ``max_bytes`` (``table_bytes(law)`` counts
    a law's C tables): the proved-exact law with CELL_LEAVES cells per step, halved
    while it does not fit (one cell is the scan of every candidate), then the measured
    reduction (:func:`reduced`) the same way; the last one tried if none fits.
    ``progress(done, total)`` after each step's cells of each law tried,
    ``reduce_progress`` after each step of the reduction."""
    leaves = [CELL_LEAVES // 2 ** i for i in range(1, CELL_LEAVES.bit_length()) if CELL_LEAVES // 2 ** i > 1]
    tried = law
    for base in (law, None):
        if base is None:
            if not law.exact:
                break
            base = reduced(law, progress=reduce_progress)
        if table_bytes(base) <= max_bytes:
            return base
        one = with_cells(base, 1, progress)  # the fewest bytes this base can have
        if table_bytes(one) > max_bytes:
            tried = one
            continue
        for n in leaves:
            tried = with_cells(base, n, progress)
            if table_bytes(tried) <= max_bytes:
                return tried
        return one
    return tried


def reference_tables(task: SwitchedTask, box: StateBox, ks, kind: str = "receding") -> tuple[dict, tuple]:
    """The exact reference of the exactness check: per step, every candidate of steps 1-2
    (no LP test, dominance, reduction or rounding margin). The cheapest feasible one at x
    (among those its charges left allow) is the optimum of the remaining-horizon task."""
    check_supported(task, box)
    count = ChargeCount.of(task, kind, closed_entry=True)
    tails, rows, maps, lo_w, hi_w = generate(task, box, count)
    return {k: table_of(k, tails[k], maps, lo_w, hi_w, box, count) for k in ks}, tuple(maps)


def law_reference(task: SwitchedTask, law: AffineLaw, ks) -> tuple[dict, tuple]:
    """:func:`reference_tables` of the steps ``ks``, taken from ``law`` when its
    generation kept them (the same deterministic steps 1-2), else generated."""
    if law.reference and all(k in law.reference for k in ks):
        return {k: law.reference[k] for k in ks}, law.M
    return reference_tables(task, law.box, ks, law.kind)

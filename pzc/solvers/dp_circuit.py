"""Exact dynamic program over circuit states of a switched task (thesis Case 2).

Accepts: a :class:`~pzc.task.switched.SwitchedTask` (affine modes with guards, a mode
graph whose edges carry constant energies, closings of the supply and switches, loads
with final boxes, objective "energy" in either convention, "final" or "switches",
optional limit on closings of the supply switch). The ``enumerate`` back end sends it
the tasks with a continuous circuit state and the finite-state ones with objective
"final"; the other finite-state tasks go to :mod:`pzc.solvers.dp_finite`.

Produces: a :class:`~pzc.ir.Solution` with ``levels`` (mode index per step),
``objective`` in physical units (J, V or a count), status OPTIMAL or INFEASIBLE, and
``info`` with the search statistics and ``certified`` (True: optimality is proven).
Nothing else is ever returned: when the state budget or the time limit runs out the
search raises :class:`~pzc.solvers.exact.SearchCutShort` (a :class:`~pzc.solvers.base.BackendRefused`
that says which limit it was; the caller words the advice, as only it knows what else
ran). The budgets ``max_states`` / ``max_expanded`` are counts, so they decide the same
way on every machine; ``options.time_limit`` is wall clock.

Method: a forward dynamic program over the steps. A state after k steps is

    (circuit state c(k-1), class of the previous mode, closings used, per-load
     contribution of the inputs so far to the final signals)

where the final signals are affine in the node inputs, s_l(N) = S A^N x0 +
sum_k Phi_l[:, k] c_node(l)(k) (eq 2.7), so the partial sum *is* the actuator state as
far as the future is concerned. The class of a mode is what of it the future can see:
its successor set in the graph, the constant energies of its out-edges (objective
"energy"), whether it is a charge mode and which out-edges close the supply (only with a
charge limit), and the mode itself for the "switches" objective. States with identical
keys (c and contributions rounded far below the acceptance tolerance) have the same
futures and are merged, keeping the best objective so far ("final": the past costs
nothing, so they merge outright). With a charge limit a state is also dropped when a
state with the same key but for the closings has used no more closings and has an
objective so far no worse (:meth:`_Search._undominated` says why that is safe).

Every new state is then bounded by interval reasoning from its own c: boxes of the
circuit state per previous mode are pushed through the mode graph for the remaining
steps (guards ignored, no edge that closes the supply when no closing is left),
which bounds every later node voltage. That gives (a) the range of each final signal
still reachable, so states whose box cannot be hit are dropped, and the same test for
each load's pairs of final signals together (the contribution the later inputs can
still add is a zonotope in the pair's plane; it must meet the box, which is tested on
the separating axes of both, :meth:`_Search._joint`), and (b) an optimistic
bound on the objective: the last value of the objective node, or the energy so far plus
a lower bound of the energy still to draw (the cheapest step costs over the boxes, plus
one charging if the box cannot be hit without closing the supply again). States that
cannot beat the incumbent are dropped (branch and bound). The incumbent comes from
beam runs of the same search (widths BEAM_WIDTHS, each pruned by the incumbent so far);
after each but the widest an exact run capped at PROBE_STATES states per step is tried,
and the exact run with the full budget comes last: whichever exact run ends proves the
incumbent or improves it (:func:`_incumbent_and_proof`). A beam run that never had to
cut (no step had more states than the width) is itself the exact run from its starting
incumbent, and certifies without a further pass.

The cost of a step is :meth:`SwitchedTask.step_energy`: the edge's constant, the state
part W·terms(c(k-1)) and the hold (eq 3.13); the bounds add each mode's cheapest
in-edge constant.

Feasibility tolerance: the rule of :mod:`pzc.solvers.exact` (``REL_TOL`` relative to
the box, or to the signal's largest magnitude for a box ``[0, 0]``). The returned
sequence is re-run with :meth:`SwitchedTask.run` and re-checked against that rule.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from pzc.ir import Solution, Status
from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.solvers.exact import (FinalRows, SearchCutShort, check_initial_mode, empty_box,
                               final_tolerance, objective_scale, voltage_scale)
from pzc.task.switched import SwitchedTask
from pzc.util.blas import in_one_blas_thread

DEFAULT_MAX_STATES = 1_000_000  # live states in one step of the dynamic program
DEFAULT_MAX_EXPANDED = 30_000_000  # children generated over the whole search
SOLVER_NAME = "enumerate (exact DP)"
# incumbent beams, widest last; between two, an exact pass capped at PROBE_STATES states
# per step (docs/performance.md, "Issue 13 item 4, second round": 3.3.6 at 3 ms needs
# the 8192 beam's incumbent)
BEAM_WIDTHS = (128, 1024, 8192)
PROBE_STATES = 16_384
FEASIBILITY_BEAM_WIDTHS = (256, 4096, 32768)
_BOUND_CHUNK = 20_000


_MIX = np.random.default_rng(20261213).integers(1, 2**62, size=64, dtype=np.int64) | 1


def _row_hash(key: np.ndarray) -> np.ndarray:
    """One int64 per row (wrapping multiply-add); equal rows hash equally."""
    h = np.zeros(key.shape[0], np.int64)
    with np.errstate(over="ignore"):
        for j in range(key.shape[1]):
            h = h * np.int64(1000003) + key[:, j] * _MIX[j % _MIX.size]
    return h


def _rows(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``a[idx]`` along the first axis. ndarray.take: for a 2-D ``a`` numpy's fancy
    indexing is an order of magnitude slower (measured, docs/performance.md), and the
    method skips np.take's Python wrapper (the DP calls this thousands of times)."""
    return a.take(idx, axis=0)


def _runs(key: np.ndarray, perm: np.ndarray) -> np.ndarray:
    """Mask over ``perm`` (rows sorted by hash): True where a row starts a new key. Only
    rows with identical keys are ever put in one run (a hash collision merely splits)."""
    ks = _rows(key, perm)
    new = np.ones(len(perm), bool)
    if len(perm) > 1:
        new[1:] = np.any(ks[1:] != ks[:-1], axis=1)
    return new


def _groups(key: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows sorted by hash: (the order ``perm``, the start of each run of identical keys
    in it, the run number of each position)."""
    perm = np.argsort(_row_hash(key))
    new = _runs(key, perm)
    return perm, np.flatnonzero(new), np.cumsum(new) - 1


def _first_of_runs(key: np.ndarray, rank: Optional[np.ndarray]) -> np.ndarray:
    """Indices of one row per distinct key: the smallest ``rank``, then the smallest
    index (the same row whatever order the sort left equal hashes in)."""
    if not len(key):
        return np.zeros(0, np.int64)
    perm, starts, gid = _groups(key)
    pick = np.ones(len(perm), bool)
    if rank is not None:
        r = rank.take(perm)
        pick = r == np.take(np.minimum.reduceat(r, starts), gid)
    return np.minimum.reduceat(np.where(pick, perm, np.iinfo(np.int64).max), starts)


def _group_index(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(representative row per group of identical keys: its smallest index, group
    number of every row)."""
    perm, starts, gid = _groups(key)
    inv = np.empty(len(perm), np.int64)
    inv[perm] = gid
    return np.minimum.reduceat(perm, starts), inv


def _close_raw(a: np.ndarray, b: np.ndarray, q: float) -> bool:
    """Equal infinities (empty boxes) and finite entries within q. The caller ignores
    invalid-value warnings: inf - inf is nan and compares False, but equal infinities
    pass a == b; an infinity against a finite value or the opposite one differs by inf."""
    return bool(np.all((a == b) | (np.abs(a - b) <= q)))


def _inside(tlo, thi, wlo, whi) -> bool:
    """Every box (tlo, thi) empty or inside (wlo, whi), per mode and group."""
    empty = np.any(tlo > thi, axis=-1)
    inside = np.all((tlo >= wlo) & (thi <= whi), axis=-1)
    return bool(np.all(empty | inside))


class _Refused(Exception):
    """Internal: budget exhausted (raised as SearchCutShort by the caller, with numbers)."""

    def __init__(self, message: str, by_clock: bool = False):
        super().__init__(message)
        self.by_clock = by_clock


class _ProbeFull(Exception):
    """Internal: a probe (an exact pass capped below the budget) had more states in a step
    than its cap; the caller widens the incumbent beam and tries again."""


def accepts(task: SwitchedTask) -> bool:
    """Any objective but ``minimize error`` (a finite-state task's, see dp_finite)."""
    return task.objective in ("energy", "final", "switches")


@dataclass
class _Prep:
    """Everything the search needs, precomputed once per task."""

    n_modes: int
    A: np.ndarray  # (M, n, n)
    b: np.ndarray  # (M, n)
    Apos: np.ndarray
    Aneg: np.ndarray
    succ: list
    preds: list
    is_charge: np.ndarray  # (M,) bool
    pred_mask: np.ndarray  # (M, M) bool: [a, b] when b may follow a
    cls: np.ndarray  # (M,) class id of each mode
    nodes: np.ndarray  # (R,) node feeding each final row
    Phi: np.ndarray  # (R, N)
    free: np.ndarray  # (R,)
    lo: np.ndarray  # (R,) box
    hi: np.ndarray
    tol: np.ndarray  # (R,) acceptance tolerance
    slack: np.ndarray  # (R,) tolerance plus rounding noise, for the pruning tests
    q_c: float  # rounding grid of circuit voltages in state keys
    q_s: np.ndarray  # (R,) rounding grid of contributions in state keys
    limit: Optional[int]
    sign: float  # +1 minimise, -1 maximise
    obj_scale: float  # typical objective magnitude (J, V or 1): ties are within 1e-12 of it
    ApT: np.ndarray = None  # (M, n, n) transposes of Apos / Aneg / A, for matmul
    AnT: np.ndarray = None
    AT: np.ndarray = None
    pred_groups: tuple = ()  # ((targets, predecessors), ...): target modes sharing a pred set
    pred_groups_nc: tuple = ()  # closing targets, predecessors over edges that do not close
    cost_w: np.ndarray = None  # (M, n): per-node weight of the step's supply energy
    guarded: tuple = ()  # modes with a guard G c <= h
    hold: np.ndarray = None  # (M,): supply energy of holding the mode's supplied nodes (eq 3.13)
    edge_J: np.ndarray = None  # (M, M): constant energy of the edge a -> b (0 off the graph)
    edge_J_in: np.ndarray = None  # (M,): the cheapest constant of an edge into the mode
    closes: np.ndarray = None  # (M, M) int64: the edge a -> b closes the supply (eq 3.21)
    switch: np.ndarray = None  # (M, M) int64: the edge a -> b changes the mode
    closing_targets: np.ndarray = None  # (M,) bool: charge modes and modes a closing enters
    # per-edge arrays, flat index a * M + b, read by one gather per child
    step_J_flat: np.ndarray = None  # (M*M,): edge constant plus the hold of b (eq 3.13)
    closes_flat: np.ndarray = None  # (M*M,) int64: closes the supply
    switch_flat: np.ndarray = None  # (M*M,) int64: changes the mode
    supplies: np.ndarray = None  # (M,) bool: the mode draws energy from the supply (W[m] != 0)
    pairs: np.ndarray = None  # (P, 2): final rows of one load, both with a finite box
    row_scale: np.ndarray = None  # (R,): the largest magnitude each final signal can take


def _edge_arrays(task: SwitchedTask) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(constant energy, closes the supply, switches) of every edge a -> b as (M, M)
    arrays, 0 where b may not follow a."""
    M = len(task.modes)
    energy, closes, switch = np.zeros((M, M)), np.zeros((M, M), np.int64), np.zeros((M, M), np.int64)
    for a, b, d in task.edges():
        energy[a, b], closes[a, b], switch[a, b] = d["energy_J"], d["charges"], d["switch"]
    return energy, closes, switch


def _prepare(task: SwitchedTask) -> _Prep:
    M, N = len(task.modes), int(task.steps)
    A = np.array([m.A for m in task.modes], dtype=float).reshape(M, task.n_nodes, task.n_nodes)
    b = np.array([m.b for m in task.modes], dtype=float).reshape(M, task.n_nodes)
    succ = task.successors()
    preds = [[p for p in range(M) if m in succ[p]] for m in range(M)]
    is_charge = np.array([task.is_charge(m) for m in range(M)], bool)
    edge_J, closes, switch = _edge_arrays(task)
    limit = task.charge_limit
    keys, cls = {}, np.empty(M, np.int64)
    for m in range(M):
        key = (tuple(succ[m]), bool(is_charge[m]) if limit is not None else False,
               m if task.objective == "switches" else -1,
               edge_J[m].tobytes() if task.objective == "energy" else b"",
               closes[m].tobytes() if limit is not None else b"")
        cls[m] = keys.setdefault(key, len(keys))

    rows = FinalRows.of(task)
    R, nodes, Phi, free, lo, hi = len(rows), rows.nodes, rows.Phi, rows.free, rows.lo, rows.hi
    vscale = voltage_scale(task)
    scale = np.abs(free) + np.abs(Phi).sum(axis=1) * vscale
    tol = final_tolerance(lo, hi, scale)
    slack = tol + 1e-12 * np.maximum(scale, 1.0)
    obj_scale = objective_scale(task)
    pred_mask = np.zeros((M, M), bool)
    for a_, ss in enumerate(succ):
        pred_mask[a_, ss] = True
    Apos, Aneg = np.clip(A, 0, None), np.clip(A, None, 0)
    # supply energy of entering m from c_prev: cost_w[m] @ task.energy_terms(c_prev)
    cost_w = task.energy_weights()
    edge_J_in = np.array([edge_J[pred_mask[:, m], m].min() if pred_mask[:, m].any() else 0.0
                          for m in range(M)]).reshape(M)
    # without a closing left, the relaxation only takes edges that do not close the supply
    closing_targets = is_charge | closes.any(axis=0).astype(bool)
    return _Prep(M, A, b, Apos, Aneg, succ, preds, is_charge, pred_mask,
                 cls, nodes, Phi, free, lo, hi, tol, slack,
                 1e-10 * vscale, 1e-3 * tol, limit, -1.0 if task.sense == "maximize" else 1.0,
                 obj_scale, Apos.transpose(0, 2, 1).copy(), Aneg.transpose(0, 2, 1).copy(),
                 A.transpose(0, 2, 1).copy(), _pred_groups(pred_mask, np.ones(M, bool)),
                 _pred_groups(pred_mask & (closes == 0), closing_targets), cost_w,
                 tuple(m for m, mode in enumerate(task.modes) if mode.G.size), task.hold_energies(),
                 edge_J, edge_J_in, closes, switch, closing_targets,
                 (edge_J + task.hold_energies()[None, :]).ravel(), closes.ravel(), switch.ravel(),
                 np.any(cost_w != 0, axis=1), _row_pairs(rows), scale)


def _row_pairs(rows: FinalRows) -> np.ndarray:
    """(P, 2) index pairs of final rows that belong to one load and have finite boxes:
    the signals the joint reachability test of :meth:`_Search._joint` looks at together."""
    finite = np.isfinite(rows.lo) & np.isfinite(rows.hi)
    pairs = [(i, j) for i in range(len(rows)) for j in range(i + 1, len(rows))
             if rows.load[i] == rows.load[j] and finite[i] and finite[j]]
    return np.array(pairs, np.int64).reshape(len(pairs), 2)


def _pred_groups(pred_mask: np.ndarray, targets: np.ndarray) -> tuple:
    """Target modes (where ``targets``) grouped by their set of predecessors in
    ``pred_mask``: ((target indices, predecessor indices), ...)."""
    groups = {}
    for m in np.flatnonzero(targets):
        col = pred_mask[:, m]
        groups.setdefault(col.tobytes(), (col, []))[1].append(m)
    return tuple((np.array(ms, np.int64), np.flatnonzero(col)) for col, ms in groups.values())


def _cost_lb(task: SwitchedTask, p: _Prep, lo: np.ndarray, hi: np.ndarray,
             modes: Optional[np.ndarray] = None) -> np.ndarray:
    """Lower bound of the supply energy of entering a mode from any c_prev in [lo, hi]
    (boxes of shape (..., n)) along any of its in-edges, minimised over ``modes``
    (default: every mode): shape (...)."""
    vs = task.supply
    if task.energy_convention == "quadratic":
        f = vs**2 - np.maximum(lo**2, hi**2)
    else:
        f = vs - hi
    w = p.cost_w if modes is None else p.cost_w[modes]
    hold = p.hold if modes is None else p.hold[modes]
    edge = p.edge_J_in if modes is None else p.edge_J_in[modes]
    return (f @ w.T + hold + edge).min(axis=-1)


class _Search:
    def __init__(self, task: SwitchedTask, options: SolveOptions, max_states: int,
                 max_expanded: int, t0: float):
        self.task, self.options, self.t0 = task, options, t0
        self.p = _prepare(task)
        self.max_states, self.max_expanded = int(max_states), int(max_expanded)
        # boxes per (rounded c, prev, allow): dict key -> slot of a pool of
        # (N+1, n) rows, filled up to pool_len[slot] remaining steps
        self.box_cache = {}
        self.pool_len = np.zeros(256, np.int64)
        self.pool_lo = np.empty((256, int(task.steps) + 1, task.n_nodes))
        self.pool_hi = np.empty((256, int(task.steps) + 1, task.n_nodes))
        self.q_box = 1e-6 * max(1.0, abs(task.supply), float(np.abs(task.c0).max()) if task.n_nodes else 0.0)
        self.expanded = 0
        self.stats = {"states": 0, "merged": 0, "pruned_unreachable": 0, "pruned_bound": 0,
                      "guard_blocked": 0, "dominated": 0, "pruned_jointly": 0}

    # ---------------------------------------------------------------- bounds
    def _boxes(self, c, prev, allow, steps):
        """Hull boxes of the circuit state after t = 0..steps further steps from point c
        with previous mode ``prev`` (relaxation: guards ignored; a charge mode is entered
        from a non-charge mode only where ``allow``). Returns lo, hi of shape
        (steps+1, G, n). Results are cached per (c, prev, allow): the boxes do not depend
        on the step the state is at, only on how many steps remain."""
        G, n = c.shape
        keys = np.column_stack([np.round(c / self.p.q_c).astype(np.int64), prev, allow])
        keys = np.ascontiguousarray(keys).view(f"V{keys.itemsize * keys.shape[1]}").ravel().tolist()
        cache, need = self.box_cache, steps + 1
        slots = np.array([cache.get(kb, -1) for kb in keys], np.int64)
        miss = np.flatnonzero((slots < 0) | (self.pool_len[np.maximum(slots, 0)] < need))
        if miss.size:
            lo, hi = self._boxes_now(_rows(c, miss), prev[miss], allow[miss], steps)
            for j, i in enumerate(miss.tolist()):
                slot = cache.get(keys[i], -1)
                if slot < 0:
                    slot = cache[keys[i]] = self._new_slot()
                self.pool_lo[slot, :need] = lo[:, j]
                self.pool_hi[slot, :need] = hi[:, j]
                self.pool_len[slot] = need
                slots[i] = slot
        H_lo = _rows(self.pool_lo, slots)[:, :need].transpose(1, 0, 2)
        H_hi = _rows(self.pool_hi, slots)[:, :need].transpose(1, 0, 2)
        return H_lo, H_hi

    def _new_slot(self) -> int:
        """A free row of the box cache's pool (grown by doubling)."""
        slot = len(self.box_cache)
        if slot >= self.pool_len.size:
            cap = 2 * self.pool_len.size
            shape = (cap,) + self.pool_lo.shape[1:]
            lo, hi = np.empty(shape), np.empty(shape)
            lo[:self.pool_len.size], hi[:self.pool_len.size] = self.pool_lo, self.pool_hi
            ln = np.zeros(cap, np.int64)
            ln[:self.pool_len.size] = self.pool_len
            self.pool_lo, self.pool_hi, self.pool_len = lo, hi, ln
        return slot

    def _boxes_now(self, c, prev, allow, steps):
        p = self.p
        G, n = c.shape
        M = p.n_modes
        inf = np.inf
        lo = np.full((M, G, n), inf)
        hi = np.full((M, G, n), -inf)
        lo[prev, np.arange(G)] = c
        hi[prev, np.arange(G)] = c
        H_lo, H_hi = [c.copy()], [c.copy()]
        split = not bool(np.all(allow))
        # charge targets without a closing left are entered from charge modes only
        blocked = ~allow  # (G,)

        bsel = np.flatnonzero(blocked) if split else None
        # (index of the targets' rows to set, predecessors) per group; for the charge
        # targets of the blocked groups only those rows
        groups_all = [(tg, pr) for tg, pr in p.pred_groups]
        groups_nc = [(np.ix_(tg, bsel), pr) for tg, pr in p.pred_groups_nc] if split else []
        empty_lo, empty_hi = np.full((G, n), inf), np.full((G, n), -inf)

        def hull(lo, hi, groups, a, z, where=None):
            # hull over the predecessors of every target mode, one reduction per group of
            # targets sharing a predecessor set (one group on a complete graph)
            for idx, pr in groups:
                ga, gz = over(lo, hi, pr)
                if where is None:
                    a[idx], z[idx] = ga, gz
                else:
                    a[idx], z[idx] = _rows(ga, where), _rows(gz, where)

        def over(lo, hi, pr):
            """Hull of the boxes of the modes ``pr``."""
            if pr.size == M:
                return lo.min(axis=0), hi.max(axis=0)
            if pr.size:
                return _rows(lo, pr).min(axis=0), _rows(hi, pr).max(axis=0)
            return empty_lo, empty_hi

        uniform = len(p.pred_groups) == 1 and p.pred_groups[0][0].size == M
        bM = p.b[:, None, :]

        def step(lo, hi):
            if uniform:  # every mode has the same predecessors (complete graph): one hull
                ga, gz = over(lo, hi, p.pred_groups[0][1])
                if split:
                    a, z = np.repeat(ga[None], M, axis=0), np.repeat(gz[None], M, axis=0)
                    hull(lo, hi, groups_nc, a, z, bsel)
                else:
                    a, z = ga[None], gz[None]  # broadcast over the target modes
            else:
                a, z = np.empty((M, G, n)), np.empty((M, G, n))
                hull(lo, hi, groups_all, a, z)
                if split:
                    hull(lo, hi, groups_nc, a, z, bsel)
            if (a <= z).all():
                return a @ p.ApT + z @ p.AnT + bM, z @ p.ApT + a @ p.AnT + bM
            ne = np.broadcast_to(np.all(a <= z, axis=2)[:, :, None], (M, G, 1))  # box not empty
            af = np.where(ne, a, 0.0)
            zf = np.where(ne, z, 0.0)
            l2 = af @ p.ApT + zf @ p.AnT + bM
            h2 = zf @ p.ApT + af @ p.AnT + bM
            return np.where(ne, l2, inf), np.where(ne, h2, -inf)

        err = np.seterr(invalid="ignore")  # _close_raw: inf - inf is nan, compares False
        try:
            self._iterate(step, lo, hi, H_lo, H_hi, steps)
        finally:
            np.seterr(**err)
        return np.array(H_lo), np.array(H_hi)

    def _iterate(self, step, lo, hi, H_lo, H_hi, steps):
        """The box iteration of _boxes_now (appends to H_lo, H_hi)."""
        for t in range(steps):
            nlo, nhi = step(lo, hi)
            near = _close_raw(nlo, lo, self.q_box) and _close_raw(nhi, hi, self.q_box)
            lo, hi = nlo, nhi
            H_lo.append(lo.min(axis=0))
            H_hi.append(hi.max(axis=0))
            if near and t + 1 < steps:
                # the boxes have (nearly) converged: widen them a little and check that
                # the widened boxes are invariant under one more step; then they contain
                # every later box (the interval map is monotone). Up to rounding: a hold
                # maps a box onto itself, so the check allows 1e-6 of the widening and
                # the boxes used are widened twice.
                q = self.q_box
                wlo, whi = lo - q, hi + q
                tlo, thi = step(wlo, whi)
                if _inside(tlo, thi, wlo - 1e-6 * q, whi + 1e-6 * q):
                    H_lo.extend([wlo.min(axis=0) - q] * (steps - t - 1))
                    H_hi.extend([whi.max(axis=0) + q] * (steps - t - 1))
                    break

    def _group_bounds(self, k, c, prev, allow, need_energy, need_final):
        """Per group (distinct c, previous mode, closing allowed) at step k: reachable
        range of the remaining final-signal contribution, and objective bounds."""
        task, p = self.task, self.p
        N = task.steps
        steps = N - k
        out = {}
        G = c.shape[0]
        # energy bounds also need the boxes of completions without a new closing: one
        # batch for both (the per-call overhead of the box iteration dominates)
        both = need_energy and steps > 0 and (p.limit is None or bool(np.any(allow)))
        if both:
            L2, H2 = self._boxes(np.concatenate([c, c]), np.concatenate([prev, prev]),
                                 np.concatenate([allow, np.zeros(G, bool)]), steps)
            H_lo, H_hi, nlo, nhi = L2[:, :G], H2[:, :G], L2[:, G:], H2[:, G:]
        else:
            H_lo, H_hi = self._boxes(c, prev, allow, steps)
        out["rem_lo"], out["rem_hi"] = self._rem(k, H_lo, H_hi)
        out["boxes"] = (H_lo, H_hi)  # for the joint test, run last on the survivors
        if need_final:
            node = task.objective_node
            out["final"] = H_hi[steps][:, node] if p.sign < 0 else H_lo[steps][:, node]
        if need_energy:
            # cheapest step into any mode from the box of each remaining step: (steps, G)
            base = _cost_lb(task, p, H_lo[:steps], H_hi[:steps]) if steps else np.zeros((0, G))
            out["base"] = base.sum(axis=0)
            extra = np.zeros(G)
            if p.limit is None or np.any(allow):
                # completions without a new closing: charge modes only continuing a run
                if not steps:
                    nlo, nhi = H_lo, H_hi
                out["nc_lo"], out["nc_hi"] = self._rem(k, nlo, nhi)
                if steps:
                    hl, hh = nlo[:steps].min(axis=0), nhi[:steps].max(axis=0)
                    charge = np.flatnonzero(p.closing_targets)
                    if charge.size:
                        close = _cost_lb(task, p, hl, hh, charge)
                        extra = np.maximum(0.0, close - base.max(axis=0))
            else:
                out["nc_lo"], out["nc_hi"] = out["rem_lo"], out["rem_hi"]
            out["extra"] = extra
        return out

    def _directions(self, k):
        """Per row pair and remaining step j: the normal n_j of the pair's generator
        g_j = Phi[pair, k + j] (the direction a step's input moves the two signals), and
        a[j, t] = n_j . g_t (as a[t, j] and |a|[t, j], for matrix products). Computed
        once per search for the whole horizon (:meth:`_all_directions`); step k's are
        the slices from k on."""
        normal, a, a_abs, mid, rad = self._all_directions()
        return normal[:, k:], a[:, k:, k:], a_abs[:, k:, k:], mid[:, k:], rad[:, k:, k]

    def _all_directions(self):
        """The arrays of :meth:`_directions` over the whole horizon: normals (P, N, 2),
        a and |a| as [t, j] (P, N, N), the slack-widened box's centre along each normal
        (P, N) and its radius as [j, k] (P, N, N), widened by 1e-9 of the span the pair's
        signals can take along n_j from step k on (sum over t >= k of |a[j, t]| times the
        voltage scale, plus |n_j| . row_scale)."""
        if getattr(self, "_dir_all", None) is None:
            p = self.p
            g = p.Phi[p.pairs]  # (P, 2, N)
            normal = np.stack([-g[:, 1], g[:, 0]], axis=2)  # (P, N, 2)
            a = np.einsum("pji,pit->pjt", normal, g)  # (P, N, N) as [j, t]
            tail = np.cumsum(np.abs(a)[:, :, ::-1], axis=2)[:, :, ::-1]  # [j, k]: t >= k
            mid, rad = (p.lo + p.hi)[p.pairs] / 2, ((p.hi - p.lo) / 2 + p.slack)[p.pairs]
            box_mid = np.einsum("pji,pi->pj", normal, mid)
            box_rad = np.einsum("pji,pi->pj", np.abs(normal), rad)
            rs_span = np.einsum("pji,pi->pj", np.abs(normal), p.row_scale[p.pairs])
            span = tail * voltage_scale(self.task) + rs_span[:, :, None]
            at = a.transpose(0, 2, 1).copy()
            self._dir_all = (normal, at, np.abs(at), box_mid, box_rad[:, :, None] + 1e-9 * span)
        return self._dir_all

    def _zonotope(self, k, H_lo, H_hi):
        """Range of n_j . (the pair's remaining contribution) per group, pair and
        direction j (:meth:`_directions`), each later node input anywhere in its box:
        shapes (G, P, D). Infinite where a box is not finite (no test)."""
        p = self.p
        _, a, a_abs, box_mid, box_rad = self._directions(k)
        G, P = H_lo.shape[1], len(p.pairs)
        gap, reach = np.empty((G, P, a.shape[2])), np.empty((G, P, a.shape[2]))
        for q, node in enumerate(p.nodes[p.pairs[:, 0]]):  # a few pairs: two products each
            lo, hi = H_lo[1:, :, node].T, H_hi[1:, :, node].T  # (G, steps)
            # the zonotope's centre and radius along each normal, against the box's
            gap[:, q] = box_mid[q] - ((lo + hi) / 2) @ a[q]
            reach[:, q] = box_rad[q] + ((hi - lo) / 2) @ a_abs[q]
        bad = ~(np.isfinite(gap) & np.isfinite(reach))
        if bad.any():  # a box that is not finite: no test for that group and pair
            gap[bad], reach[bad] = 0.0, np.inf
        return gap, reach

    def _joint(self, k, s_now, gap, reach):
        """Keep mask of the joint test: for each load's pair of final signals, the set
        the remaining inputs can still add is (in the relaxation of independent inputs
        in their boxes) a zonotope with one generator per step, and the pair must land
        in the (slack-widened) box. Two convex polygons are disjoint exactly when one of
        their edge normals separates them (the separating axis theorem), so besides the
        two axes (the per-signal test of :meth:`_assess`) the normals of the generators
        are tested. Only states no completion can bring into the box are dropped: a
        relaxation of the reachable set can only keep too many."""
        p = self.p
        normal = self._all_directions()[0][:, k:]
        # along n: the box minus s_now has centre box_mid - n.s_now, the contribution
        # zonotope its own centre; they overlap when the centres are within both radii
        along = np.einsum("spi,pji->spj", s_now[:, p.pairs], normal)  # (S, P, D)
        np.subtract(gap, along, out=along)
        np.abs(along, out=along)
        return (along <= reach).reshape(along.shape[0], -1).all(axis=1)

    def _rem(self, k, H_lo, H_hi):
        """Range of the contribution of steps k..N-1 to every final row, each node input
        anywhere in its box of that step (interval sum)."""
        p = self.p
        steps = H_lo.shape[0] - 1
        G, R = H_lo.shape[1], len(p.nodes)
        if steps == 0 or R == 0:
            return np.zeros((G, R)), np.zeros((G, R))
        ph = p.Phi[:, k:k + steps].T[:, None, :]  # (steps, 1, R)
        a, z = H_lo[1:][:, :, p.nodes] * ph, H_hi[1:][:, :, p.nodes] * ph
        return np.minimum(a, z).sum(axis=0), np.maximum(a, z).sum(axis=0)

    def _assess(self, k, c, prev, closings, contrib, g, best, feasible_only=False):
        """Keep mask and priority (smaller = better) of the states at step k.

        The states are bounded group by group (distinct c, previous mode, closing
        allowed), ``_BOUND_CHUNK`` groups at a time. Per chunk the cheap tests come first
        (each final signal's reachable range, the objective bound) and the joint test of
        :meth:`_joint` last, on the states both kept only: the keep mask is the
        conjunction of the tests, so their order changes nothing but the work (on
        recovery_dynamic `least_energy` the bound removes every state the joint test
        would, and the joint test now sees only the few it keeps)."""
        task, p = self.task, self.p
        S = c.shape[0]
        allow = (np.ones(S, bool) if p.limit is None else closings < p.limit)
        gkey = np.column_stack([np.round(c / p.q_c).astype(np.int64), prev.astype(np.int64),
                                allow.astype(np.int64)])
        first, inv = _group_index(gkey)
        need_energy = task.objective == "energy" and not feasible_only
        need_final = task.objective == "final" and not feasible_only
        if first.size <= _BOUND_CHUNK:  # one chunk: every state, in its own order
            gb = self._group_bounds(k, _rows(c, first), prev.take(first), allow.take(first),
                                    need_energy, need_final)
            return self._assess_chunk(k, inv, gb, p.free + contrib, g, best, feasible_only)
        order = np.argsort(inv, kind="stable")  # the states of each chunk are contiguous
        ends = np.searchsorted(inv.take(order), np.arange(_BOUND_CHUNK, first.size + _BOUND_CHUNK,
                                                              _BOUND_CHUNK))
        ok, bound, margin = np.empty(S, bool), np.empty(S), np.empty(S)
        start = 0
        for chunk, s0 in enumerate(range(0, first.size, _BOUND_CHUNK)):
            sel = first[s0:s0 + _BOUND_CHUNK]
            rows = order[start:ends[chunk]]
            start = ends[chunk]
            gb = self._group_bounds(k, _rows(c, sel), prev.take(sel), allow.take(sel), need_energy,
                                    need_final)
            ok[rows], bound[rows], margin[rows] = self._assess_chunk(
                k, inv.take(rows) - s0, gb, p.free + _rows(contrib, rows), g.take(rows),
                best, feasible_only)
        return ok, bound, margin

    def _assess_chunk(self, k, grp, gb, s_now, g, best, feasible_only):
        """_assess for the states of one chunk of groups (``grp``: each state's group in
        the chunk, ``gb``: the groups' bounds)."""
        task, p = self.task, self.p
        S = grp.size
        rlo, rhi = _rows(gb["rem_lo"], grp), _rows(gb["rem_hi"], grp)
        ok = np.all((s_now + rhi >= p.lo - p.slack) & (s_now + rlo <= p.hi + p.slack), axis=1)
        self.stats["pruned_unreachable"] += int(S - ok.sum())
        # optimistic objective (in minimisation form) and a margin for the beam
        if task.objective == "final" and not feasible_only:
            bound = p.sign * gb["final"].take(grp)
        elif task.objective == "energy" and not feasible_only:
            nlo, nhi = _rows(gb["nc_lo"], grp), _rows(gb["nc_hi"], grp)
            nc_ok = np.all((s_now + nhi >= p.lo - p.slack) & (s_now + nlo <= p.hi + p.slack), axis=1)
            bound = g + gb["base"].take(grp) + np.where(nc_ok, 0.0, gb["extra"].take(grp))
        elif feasible_only:
            bound = np.zeros(S)  # beams rank by the feasibility margin alone
        else:
            bound = g.copy()
        if best is not None:
            good = bound < best - 1e-12 * max(abs(best), p.obj_scale)
            self.stats["pruned_bound"] += int((ok & ~good).sum())
            ok &= good
        steps = int(task.steps) - k
        if len(p.pairs) and steps > 1 and ok.any():  # the joint test, on what is left
            idx = np.flatnonzero(ok)
            H_lo, H_hi = gb["boxes"]
            local = grp.take(idx)
            if 4 * idx.size < H_lo.shape[1]:  # few survivors: only their groups' zonotopes
                groups, local = np.unique(local, return_inverse=True)
                H_lo, H_hi = H_lo.take(groups, axis=1), H_hi.take(groups, axis=1)
            gap, reach = self._zonotope(k, H_lo, H_hi)
            joint = self._joint(k, _rows(s_now, idx), _rows(gap, local), _rows(reach, local))
            self.stats["pruned_jointly"] += int(idx.size - joint.sum())
            ok[idx[~joint]] = False
        width = np.maximum(p.hi - p.lo, p.tol)
        margin = np.min(np.minimum(s_now + rhi - p.lo, p.hi - s_now - rlo) / width, axis=1) \
            if len(p.nodes) else np.zeros(S)
        return ok, bound, margin

    # ---------------------------------------------------------------- search
    def _check_time(self):
        tl = self.options.time_limit
        if tl is not None and time.perf_counter() - self.t0 > tl:
            raise _Refused(f"time limit of {tl:g} s reached after {self.expanded:,} states "
                           f"expanded ({self.stats['states']:,} kept)", by_clock=True)

    def _children(self, k, c, prev, closings, contrib, g):
        """Every (state, mode) pair the graph, the guards and the charge limit allow, in
        mode-major order (all children of mode 0, then mode 1, ...): (parent, mode,
        circuit state, closings, contributions, objective so far) of each child, or None
        when there is none. Costs come from the per-edge arrays of _Prep (one gather each)."""
        task, p = self.task, self.p
        allowed = _rows(p.pred_mask, prev)  # (S, M)
        for m in p.guarded:
            mode = task.modes[m]
            col = allowed[:, m]
            okg = np.all(c @ mode.G.T <= mode.h + 1e-9, axis=1)
            self.stats["guard_blocked"] += int((col & ~okg).sum())
            allowed[:, m] = col & okg
        if p.limit is not None:
            allowed &= closings[:, None] + _rows(p.closes, prev) <= p.limit
        mm, par = np.nonzero(allowed.T)
        if not par.size:
            return None
        edge = prev.take(par) * p.n_modes + mm  # flat index of the edge prev -> m
        cp = _rows(c, par)
        c = np.empty_like(cp)
        spent = np.zeros(par.size) if task.objective == "energy" else None
        cuts = np.searchsorted(mm, np.arange(p.n_modes + 1))
        for m in range(p.n_modes):  # A_m c + b_m, one block of children per mode
            lo, hi = cuts[m], cuts[m + 1]
            if lo == hi:
                continue
            np.matmul(cp[lo:hi], p.AT[m], out=c[lo:hi])
            c[lo:hi] += p.b[m]
            if spent is not None and p.supplies[m]:  # W[m] . terms(c(k-1)), eq 3.12
                spent[lo:hi] = task.energy_terms(cp[lo:hi]) @ p.cost_w[m]
        closings = closings.take(par)
        if p.limit is not None:
            closings += p.closes_flat.take(edge)
        if spent is not None:  # task.step_energy, vectorised
            g = g.take(par) + spent + p.step_J_flat.take(edge)
        elif task.objective == "switches":
            g = g.take(par) + p.switch_flat.take(edge)
        else:
            g = g.take(par)
        contrib = _rows(contrib, par)
        if len(p.nodes):
            contrib += p.Phi[:, k] * c[:, p.nodes]
        return par, mm, c, closings, contrib, g

    def _undominated(self, c, prev, closings, contrib, g):
        """Indices (ascending) of the states no other state dominates.

        State A dominates state B when both have the same merge key but for the closings
        (circuit state c and contributions equal on the key's grid, previous modes of one
        class) and A has used no more closings and has an objective so far no worse
        (``g``; None: the past costs nothing). Why dropping B cannot lose the optimum:
        the class fixes the successor sets, the edges' constants and which edges close
        the supply, and c fixes every later circuit state along a given mode sequence, so
        A and B have the same continuations with the same final signals (the
        contributions so far are equal) and the same costs from here on; every
        continuation B may take under the charge limit A may take too (it has used no
        more closings), and it ends with A's objective <= B's. B's best completion is
        therefore matched by A's. The key's rounding grid is the one the merge uses
        already (1e-10 of the voltage scale, far below the acceptance tolerance)."""
        key = self._merge_key(c, prev, np.zeros_like(closings), contrib)
        perm, starts, gid_sorted = _groups(key)
        gid = np.empty(len(perm), np.int64)
        gid[perm] = gid_sorted
        cost = np.zeros(len(gid)) if g is None else g
        best = np.full(starts.size, np.inf)
        keep = np.zeros(len(gid), bool)
        for used in range(int(self.p.limit) + 1):  # fewest closings first
            rows = np.flatnonzero(closings == used)
            if not rows.size:
                continue
            grp, val = gid[rows], cost[rows]
            keep[rows] = val < best[grp]
            np.minimum.at(best, grp, val)
        return np.flatnonzero(keep)

    def _merge_key(self, c, prev, closings, contrib):
        """Integer key of each state: equal keys have the same futures (module docstring)."""
        p = self.p
        n, R = c.shape[1], contrib.shape[1]
        key = np.empty((c.shape[0], n + 1 + (p.limit is not None) + R), np.int64)
        key[:, :n] = np.round(c / p.q_c)
        key[:, n] = p.cls.take(prev)
        if p.limit is not None:
            key[:, n + 1] = closings
        if R:
            key[:, key.shape[1] - R:] = np.round(contrib / p.q_s)
        return key

    def run(self, best: Optional[float], beam: Optional[int], feasible_only: bool,
            cap: Optional[int] = None):
        """One pass of the DP. Returns (objective in minimisation form, mode sequence)
        of the best feasible final state, or (None, None). ``cap`` (exact passes only):
        raise _ProbeFull when a step keeps more states than that, below ``max_states``."""
        task, p = self.task, self.p
        N, n = int(task.steps), task.n_nodes
        R = len(p.nodes)
        merge_cost = task.objective != "final" and not feasible_only
        init = task.mode_index(task.initial_mode)
        c = task.c0.astype(float).reshape(1, n)
        prev = np.array([init], np.int64)
        closings = np.zeros(1, np.int64)
        contrib = np.zeros((1, R))
        g = np.zeros(1)
        back = []
        self.truncated, self.pass_states = False, 0
        for k in range(N):
            self._check_time()
            kids = self._children(k, c, prev, closings, contrib, g)
            if kids is None:
                return None, None
            par, mm, c, closings, contrib, g = kids
            prev = mm
            self.expanded += par.size
            if self.expanded > self.max_expanded:
                raise _Refused(f"{self.expanded:,} states expanded by step {k + 1} of {N} "
                               f"(budget {self.max_expanded:,})")
            # merge identical states, keeping the best objective so far
            key = self._merge_key(c, prev, closings, contrib)
            sel = np.sort(_first_of_runs(key, g if merge_cost else None))
            self.stats["merged"] += int(g.size - sel.size)
            par, prev, c, closings, contrib, g = _take_all(sel, par, prev, c, closings, contrib, g)
            if p.limit is not None:
                sel = self._undominated(c, prev, closings, contrib, g if merge_cost else None)
                self.stats["dominated"] += int(g.size - sel.size)
                par, prev, c, closings, contrib, g = _take_all(sel, par, prev, c, closings, contrib, g)
            # prune: unreachable final box, objective bound
            ok, bound, margin = self._assess(k + 1, c, prev, closings, contrib, g,
                                             None if feasible_only else best, feasible_only)
            sel = np.flatnonzero(ok)
            if beam is not None and sel.size > beam:
                pr = np.lexsort((-margin[sel], bound[sel]))
                sel = np.sort(sel[pr[:beam]])
                self.truncated = True
            self.pass_states += int(sel.size)
            par, prev, c, closings, contrib, g = _take_all(sel, par, prev, c, closings, contrib, g)
            back.append((par, prev))
            if beam is None:
                self.stats["states"] += int(sel.size)
                if cap is not None and cap < self.max_states and sel.size > cap:
                    raise _ProbeFull()
                if sel.size > self.max_states:
                    raise _Refused(f"{sel.size:,} distinct reachable states after step {k + 1} of {N} "
                                   f"(budget {self.max_states:,} per step)")
            if not sel.size:
                return None, None
        # final layer: every surviving state meets the box by the slack rule; apply the
        # exact tolerance rule and pick the best
        s = p.free + contrib
        ok = np.all((s >= p.lo - p.tol) & (s <= p.hi + p.tol), axis=1) if R else np.ones(len(g), bool)
        if N == 0:
            ok = np.all((p.free >= p.lo - p.tol) & (p.free <= p.hi + p.tol)) * np.ones(1, bool)
        if not ok.any():
            return None, None
        if task.objective == "final":
            val = p.sign * (c[:, task.objective_node] if N else task.c0[[task.objective_node]].astype(float))
        else:
            val = g
        idx = np.flatnonzero(ok)
        w = int(idx[np.argmin(val[idx])])
        seq = []
        for par_k, mode_k in reversed(back):
            seq.append(int(mode_k[w]))
            w = int(par_k[w])
        return float(val[idx].min()), seq[::-1]


def _take_all(sel, *arrays):
    """Each array's rows ``sel``."""
    return tuple(_rows(a, sel) for a in arrays)


def _verify(task: SwitchedTask, seq, prep: _Prep) -> tuple[bool, dict]:
    """Re-run the sequence from c0 with the task's own maps and recount everything."""
    cost = task.sequence_cost(seq)
    ok = task.legal(seq)
    if task.charge_limit is not None:
        ok &= cost["charges"] <= task.charge_limit
    c = task.run(seq) if len(seq) else np.zeros((0, task.n_nodes))
    finals = []
    for load, phi, fr in zip(task.loads, task.input_maps(), task.free_responses()):
        finals.append(fr + (phi @ c[:, load.node] if len(seq) else 0.0))
    s = np.array([f[row.signal] for load, f in zip(task.loads, finals) for row in load.final])
    if s.size:
        ok &= bool(np.all((s >= prep.lo - prep.tol) & (s <= prep.hi + prep.tol)))
    if task.objective == "final":
        value = float(c[-1, task.objective_node]) if len(seq) else float(task.c0[task.objective_node])
    elif task.objective == "switches":
        value = float(cost["switches"])
    else:
        value = float(cost["energy_J"])
    return bool(ok), dict(cost, value=value, final_signals=s.tolist())


def _validate(task: SwitchedTask) -> Optional[Solution]:
    """Refuse what the DP cannot take; INFEASIBLE at once for an empty final box."""
    if not accepts(task):
        raise BackendRefused(f"the circuit DP cannot minimise {task.objective!r} (task "
                             f"{task.name!r}); `minimize error` needs a circuit with fixed levels")
    if task.objective == "final" and task.objective_node is None:
        raise BackendRefused("objective 'final' needs objective_node")
    check_initial_mode(task)
    return empty_box(task, lambda bad: f"empty final box for load {bad[0][0].name!r}")


def _incumbent_and_proof(search: "_Search", feasible_only: bool, info: dict):
    """Incumbents from beams, and the proof when one of the passes gives it: (objective in
    minimisation form, sequence, where it came from, proof or None). With no proof the
    caller runs the exact pass with the full budget from the incumbent returned.

    Beams rank by the objective bound and each is pruned by the incumbent so far (any
    feasible sequence is a valid incumbent); when the first finds nothing, beams ranked
    by the feasibility margin alone. A beam pass that never had to cut (every step kept
    at most w states) *is* the exact pass with the incumbent it started from: its answer
    is certified. After each beam but the widest, a probe: the exact pass capped at
    PROBE_STATES states per step. A probe that ends proves the optimum (it is the exact
    pass: the cap only ever stops it, never cuts); one that hits the cap is abandoned
    and the next, wider beam looks for a better incumbent, which is what decides how
    many states an exact pass keeps (3.3.6 at 3 ms: the 128 beam finds 0.808 uJ and
    the exact pass from it runs out of its budget; the 8192 beam finds 0.4 uJ, the
    closing every sequence pays, and the exact pass from it needs 60 k children).
    Probes and beams count against the same budgets, so the answer is the same on
    every machine."""
    best, seq, source, tried = None, None, None, False
    widths = () if feasible_only else BEAM_WIDTHS
    for i, w in enumerate(widths):
        v, s = search.run(best, beam=w, feasible_only=False)
        if v is not None and (best is None or v < best):
            best, seq, source = v, s, f"beam {w}"
        if not search.truncated:
            search.stats["states"] = search.pass_states
            return best, seq, source, f"beam {w} (never cut: exact)"
        if seq is None and i == 0:
            best, seq, source = _feasibility_beams(search)
            tried = True
        if i + 1 == len(widths):
            break
        before, states = search.expanded, search.stats["states"]
        try:
            v, s = search.run(best, beam=None, feasible_only=False, cap=PROBE_STATES)
        except _ProbeFull:
            info["probes"] += 1
            info["probe_expanded"] += search.expanded - before
            search.stats["states"] = states
            continue
        info["probe_expanded"] += search.expanded - before
        if v is not None and (best is None or v < best):
            best, seq, source = v, s, "exact DP"
        return best, seq, source, f"exact DP (probe {info['probes'] + 1})"
    if seq is None and not tried:
        best, seq, source = _feasibility_beams(search)
    return best, seq, source, None


def _feasibility_beams(search: "_Search"):
    """(objective, sequence, source) of the first feasibility beam that finds a sequence
    inside every final box, or (None, None, None)."""
    for w in FEASIBILITY_BEAM_WIDTHS:
        v, s = search.run(None, beam=w, feasible_only=True)
        if v is not None:
            return v, s, f"feasibility beam {w}"
    return None, None, None


@in_one_blas_thread
def solve_circuit(task: SwitchedTask, options: SolveOptions = SolveOptions(), *,
                  max_states: int = DEFAULT_MAX_STATES, max_expanded: int = DEFAULT_MAX_EXPANDED,
                  feasible_only: bool = False) -> Solution:
    """Exact optimum (or proof of infeasibility) of a switched task; see the module docstring.

    ``feasible_only``: stop at the first sequence that meets every final box (the
    objective is ignored and the returned one is just that sequence's value); status
    FEASIBLE for it, INFEASIBLE when none exists (proven).
    """
    t0 = time.perf_counter()
    early = _validate(task)
    if early is not None:
        early.solver = SOLVER_NAME
        return early
    search = _Search(task, options, max_states, max_expanded, t0)
    p = search.p
    info = {"certified": False, "probes": 0, "probe_expanded": 0}
    try:
        best, seq, source, proof = _incumbent_and_proof(search, feasible_only, info)
        beam_expanded = search.expanded - info["probe_expanded"]
        if proof is not None:
            info["certified"] = True
        elif not (feasible_only and seq is not None):
            v, s = search.run(best, beam=None, feasible_only=feasible_only)
            if v is not None and (best is None or v < best):
                best, seq, source = v, s, "exact DP"
            info["certified"] = True
            proof = "exact DP"
    except _Refused as exc:
        raise SearchCutShort(
            f"mode enumeration of {task.name!r} stopped: {exc}; {task.steps} steps over "
            f"{len(task.modes)} modes", exc.by_clock, search.expanded) from None
    info.update(search.stats, expanded=search.expanded, beam_expanded=beam_expanded,
                incumbent_from=source, proved_by_pass=proof, tolerance=p.tol.tolist())
    elapsed = time.perf_counter() - t0
    if seq is None:
        msg = (f"no legal mode sequence of {task.steps} steps ends inside every final box"
               + (f" with at most {task.charge_limit} closing(s) of the supply switch"
                  if task.charge_limit is not None else "")
               + f" (proven by the exact DP, {search.expanded:,} states expanded)")
        return Solution(Status.INFEASIBLE, message=msg, solver=SOLVER_NAME,
                        nodes=search.expanded, solve_s=elapsed, info=info)
    ok, recount = _verify(task, seq, p)
    if not ok:  # the DP and the task's own maps disagree: never report it as a solution
        return Solution(Status.ERROR, solver=SOLVER_NAME, nodes=search.expanded, solve_s=elapsed,
                        message="internal error: the DP's sequence fails the re-run check",
                        levels=np.array(seq, dtype=int), info=dict(info, recount=recount))
    info.update(charges=recount["charges"], energy_J=recount["energy_J"],
                switches=recount["switches"], final_signals=recount["final_signals"])
    status = Status.FEASIBLE if feasible_only else Status.OPTIMAL
    bound = recount["value"] if info["certified"] and not feasible_only else None
    return Solution(status, objective=recount["value"], levels=np.array(seq, dtype=int),
                    solver=SOLVER_NAME, bound=bound, nodes=search.expanded, solve_s=elapsed,
                    info=info)

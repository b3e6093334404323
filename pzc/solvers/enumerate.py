"""Exact enumeration of the switch automaton by meet in the middle (thesis 2.4).

Accepts: a :class:`~pzc.task.plant.DiscreteTask` (fixed voltage levels, a
linear plant, a final box, objective "energy" or "switches", optional charge limit).
The IR is ignored: this back end exploits the automaton, not a matrix.

Produces: a :class:`~pzc.ir.Solution` with ``levels`` (level index per step),
``objective`` (J or number of switches) and status OPTIMAL or INFEASIBLE.

Method. The final signals are affine in the step voltages,
``s(N) = S A^N x0 + sum_k Phi[:, k] V(l_k)`` (eq 2.7), and the cost is a sum of
per-transition costs, so a sequence splits at step ``h`` into a head (steps
``0..h-1``, starting from the initial level) and a tail (steps ``h..N-1``) joined by
one transition ``a -> b``. Both halves are enumerated over the automaton's *legal*
paths only, as numpy arrays extended one step at a time, giving
(contribution, cost, charges, end level) per path; identical points are merged. The
box ``lo <= free + c_head + c_tail <= hi`` becomes, after scaling each signal by its
half-width, an infinity-norm ball of radius 1, so the tails are put in one
``scipy.spatial.cKDTree`` per (first level, charge count) and each head asks its tree
for every tail in reach (``query_ball_point``, p=inf). Heads are taken in increasing
order of a lower bound (head cost + cheapest join + cheapest tail), in growing
batches; the search stops as soon as the bound reaches the incumbent, which is then
optimal. Tails inside a tree are sorted by cost, so the cheapest reachable one is the
smallest index returned.

Feasibility tolerance: a final value is accepted when it lies within
``1e-9 * max(|lo|, |hi|)`` of its box (the scaled primal feasibility tolerance of a
MILP solver); for a box ``[0, 0]`` the scale is the signal's largest possible
magnitude instead. The returned sequence is re-checked against that rule.

Limits: each half holds up to ``max_half_paths`` legal paths (default 2^22, counted
exactly by powers of the adjacency matrix before anything is built); larger tasks
are refused with the count and a pointer to ``--backend highs``.

``minimize error`` (the weighted squared final error, eq 2.9 with weights / eq 4.17) has
no per-step cost, so the bound-ordered join above cannot prune; it is solved exactly by
the same split with an exhaustive join instead (:meth:`EnumerateBackend._solve_error`):
heads and tails are grouped by (end level, charge count), every compatible pair is
evaluated vectorised in blocks -- hard boxes checked with the tolerance rule above,
error summed per pair -- and the least error wins (ties: the first in a fixed order).
Refused above ``max_pairs`` head-tail pairs (default 2^26, about a second per 2^24
pairs); the optimum's error is recomputed from the sequence on the linear map.

Mode automata with a continuous circuit state (a :class:`~pzc.task.switched.ModeTask`,
thesis Case 2) go to :func:`pzc.solvers.enumerate_modes.solve_modes` instead: an exact
dynamic program over reachable circuit states with dominance merging, reachability
and branch-and-bound pruning, same tolerance rule, refused beyond its state budget.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pzc.solvers.base import BackendRefused, SolveOptions, modules_available
from pzc.ir import Solution, Status

if TYPE_CHECKING:
    from pzc.task.plant import DiscreteTask
    from pzc.ir import IRModel

REL_TOL = 1e-9
DEFAULT_MAX_HALF_PATHS = 2**22
DEFAULT_MAX_PAIRS = 2**26  # minimize error: head-tail pairs of the exhaustive join
PAIR_BLOCK = 2**20  # pairs evaluated per numpy block


def final_tolerance(lo: np.ndarray, hi: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """How far outside its final box a value may lie and still be accepted (the module
    docstring's rule, shared by every exact solver): REL_TOL of the box's largest
    magnitude, or of the signal's largest possible magnitude ``scale`` for a box [0, 0],
    or REL_TOL itself when both are zero."""
    tol = REL_TOL * np.maximum(np.abs(lo), np.abs(hi))
    tol = np.where(tol > 0, tol, REL_TOL * np.asarray(scale, dtype=float))
    return np.where(tol > 0, tol, REL_TOL)


@dataclass
class _Half:
    """A set of paths: contributions (P, m), cost (P,), charges (P,), levels (P, len)."""

    contrib: np.ndarray
    cost: np.ndarray
    charges: np.ndarray
    levels: np.ndarray

    @property
    def first(self) -> np.ndarray:
        return self.levels[:, 0]

    @property
    def last(self) -> np.ndarray:
        return self.levels[:, -1]

    def __len__(self) -> int:
        return int(self.cost.shape[0])

    def take(self, idx) -> "_Half":
        return _Half(self.contrib[idx], self.cost[idx], self.charges[idx], self.levels[idx])


def _count_paths(adj: list[list[int]], start: list[int], length: int) -> int:
    """Number of legal level paths with ``length`` transitions from the ``start`` vector
    (exact Python integers: counts beyond 2^63 must not overflow)."""
    v = list(start)
    L = len(adj)
    for _ in range(length):
        v = [sum(v[i] * adj[i][j] for i in range(L)) for j in range(L)]
    return sum(v)


class EnumerateBackend:
    name = "enumerate"
    description = "exact meet-in-the-middle enumeration of legal level sequences (short horizons)"
    capabilities = frozenset({"integer", "quadratic", "exact", "task"})
    requires = ("numpy", "scipy")
    default_solver = "meet-in-the-middle"

    def __init__(self, max_half_paths: int = DEFAULT_MAX_HALF_PATHS, probe: int = 8,
                 max_pairs: int = DEFAULT_MAX_PAIRS):
        self.max_half_paths = int(max_half_paths)
        self.max_pairs = int(max_pairs)
        self.probe = int(probe)  # cheapest tails checked directly before the tree query

    def available(self) -> bool:
        return modules_available(self.requires)

    # ------------------------------------------------------------------ entry point

    def solve(self, ir: "IRModel", task: "DiscreteTask", options: SolveOptions) -> Solution:
        from pzc.task.switched import ModeTask

        if isinstance(task, ModeTask):
            from pzc.solvers.enumerate_modes import solve_modes

            return solve_modes(task, options)
        if options.solver not in (None, self.default_solver):
            raise BackendRefused(
                f"the enumerate back end has one solver, {self.default_solver!r}; "
                f"got {options.solver!r}"
            )
        t0 = time.perf_counter()
        if task.objective == "error":
            sol = self._solve_error(task, options, t0)
        else:
            sol = self._solve(task, options, t0)
        sol.solver = self.default_solver
        sol.solve_s = time.perf_counter() - t0
        return sol

    # ------------------------------------------------------------------ the method

    def _solve(self, task: "DiscreteTask", options: SolveOptions, t0: float) -> Solution:
        levels = list(task.levels)
        L, N = len(levels), int(task.steps)
        pos = {lv: i for i, lv in enumerate(levels)}
        if task.initial_level not in pos:
            raise BackendRefused(f"initial level {task.initial_level!r} is not a level of the circuit")
        init = pos[task.initial_level]
        V = task.voltages

        # transitions: legality, cost and charges of every edge
        adj = [[0] * L for _ in range(L)]
        ecost = np.full((L, L), np.inf)
        echarge = np.zeros((L, L), dtype=np.int64)
        for i, j, d in task.edges():
            adj[i][j] = 1
            ecost[i, j] = task.step_cost(d, j)
            echarge[i, j] = int(d.get("charges", 0))
        limit = task.charge_limit

        free = np.asarray(task.free_response(), dtype=float)
        Phi = np.asarray(task.input_map(), dtype=float) if N else np.zeros((free.shape[0], 0))
        rows = task.final
        sig = np.array([r.signal for r in rows], dtype=int)
        lo = np.array([r.lo for r in rows], dtype=float)
        hi = np.array([r.hi for r in rows], dtype=float)
        if np.any(lo > hi):
            bad = [task.plant.signal_names[r.signal] for r in rows if r.lo > r.hi]
            return Solution(Status.INFEASIBLE, message=f"empty final box for {', '.join(bad)}")
        free_r, Phi_r = free[sig], Phi[sig]
        scale = np.abs(free_r) + np.abs(Phi_r).sum(axis=1) * (np.abs(V).max() if L else 0.0)
        tol = final_tolerance(lo, hi, scale)
        centre = (lo + hi) / 2
        half = (hi - lo) / 2 + tol  # accepted half-width per row
        half = np.where(half > 0, half, np.finfo(float).tiny)

        # quick proof of infeasibility: the exact range of each final signal over all
        # legal sequences (DiscreteTask.signal_range, a DP over the automaton)
        if N:
            ranges = np.array([task.signal_range(r.signal) for r in rows]).reshape(-1, 2)
            rng_lo, rng_hi = ranges[:, 0], ranges[:, 1]
            miss = [i for i in range(len(rows)) if rng_hi[i] < lo[i] - tol[i] or rng_lo[i] > hi[i] + tol[i]]
            if miss:
                names, units = task.plant.signal_names, task.plant.signal_units
                parts = [f"{names[rows[i].signal]} can only reach [{rng_lo[i]:.6g}, {rng_hi[i]:.6g}] "
                         f"{units[rows[i].signal]} in {N} steps, the box asks for "
                         f"[{lo[i]:.6g}, {hi[i]:.6g}]" for i in miss]
                return Solution(Status.INFEASIBLE, message="; ".join(parts),
                                info={"reachable_range": (rng_lo.tolist(), rng_hi.tolist())})

        # choose the split h that balances the two halves, refuse when too large
        e_init = [int(i == init) for i in range(L)]
        reach_h = None
        best = None
        for h in range(0, max(N, 1)):
            n1 = _count_paths(adj, e_init, h)  # h levels from the initial one
            if N - h > 0:
                reach = self._reach(adj, init, h + 1)
                n2 = _count_paths(adj, [int(r) for r in reach], N - h - 1)
            else:
                reach, n2 = None, 1
            key = (max(n1, n2), n1 + n2)
            if best is None or key < best[0]:
                best, reach_h = (key, h, n1, n2), reach
        (_, h, n1, n2) = best
        if max(n1, n2) > self.max_half_paths:
            raise BackendRefused(
                f"enumeration too large: {N} steps over {L} levels give {max(n1, n2):,} legal "
                f"paths in one half of the meet-in-the-middle split (limit "
                f"{self.max_half_paths:,}, about 2^{int(np.log2(self.max_half_paths))}); "
                f"shorten the horizon or use `--backend highs`"
            )

        ldtype = np.uint8 if L < 256 else np.int32
        # heads: levels 0..h-1 from the initial level
        heads = self._enumerate(
            _Half(np.zeros((1, len(rows))), np.zeros(1), np.zeros(1, np.int64),
                  np.full((1, 1), init, ldtype)),
            range(0, h), Phi_r, V, adj, ecost, echarge, limit,
        )
        # heads keep the initial level as column 0, so their last level is the join's a
        info = {"split": h, "paths": (n1, n2), "tolerance": tol.tolist()}

        if N == 0:  # no steps: the free response alone must fit
            s = free_r
            if np.all(np.abs(s - centre) <= half):
                return Solution(Status.OPTIMAL, objective=0.0, levels=np.zeros(0, int), info=info)
            return Solution(Status.INFEASIBLE, message="the free response misses the final box",
                            info=info)

        starts = np.flatnonzero(reach_h)
        tails = self._enumerate(
            _Half(Phi_r[:, h][None, :] * V[starts][:, None], np.zeros(len(starts)),
                  np.zeros(len(starts), np.int64), starts.astype(ldtype)[:, None]),
            range(h + 1, N), Phi_r, V, adj, ecost, echarge, limit,
        )
        heads = self._dedupe(heads, keep_charges=limit is not None, end="last")
        tails = self._dedupe(tails, keep_charges=limit is not None, end="first")
        info["unique"] = (len(heads), len(tails))
        return self._join(task, heads, tails, free_r, centre, half, lo, hi, tol, ecost,
                          echarge, limit, levels, options, t0, info)

    # ------------------------------------------------------------- minimize error

    def _solve_error(self, task: "DiscreteTask", options: SolveOptions, t0: float) -> Solution:
        """Exact least weighted final error: split, enumerate both halves, exhaustive join."""
        from pzc.solvers.error_terms import ErrorTerms

        et = ErrorTerms(task)
        L, N, init = et.L, et.N, et.init
        adj = [[int(np.isfinite(et.legal_cost[a, b])) for b in range(L)] for a in range(L)]
        ecost = np.where(np.isfinite(et.legal_cost), 0.0, np.inf)
        limit = task.charge_limit
        if N == 0:
            s = et.free
            if not et.inside(s[None, :])[0]:
                return Solution(Status.INFEASIBLE, message="the free response misses the final box")
            return Solution(Status.OPTIMAL, objective=float(et.error(s[None, :])[0]),
                            levels=np.zeros(0, int), info={"pairs": 0})
        h, n1, n2, reach = self._split(adj, init, N)
        if max(n1, n2) > self.max_half_paths:
            raise BackendRefused(self._too_large(N, L, f"{max(n1, n2):,} legal paths in one half "
                                                 f"(limit {self.max_half_paths:,})"))
        ldtype = np.uint8 if L < 256 else np.int32
        rows_phi, V = et.Phi, et.V
        heads = self._enumerate(
            _Half(np.zeros((1, et.m)), np.zeros(1), np.zeros(1, np.int64), np.full((1, 1), init, ldtype)),
            range(0, h), rows_phi, V, adj, ecost, et.CH.astype(np.int64), limit)
        starts = np.flatnonzero(reach)
        tails = self._enumerate(
            _Half(rows_phi[:, h][None, :] * V[starts][:, None], np.zeros(len(starts)),
                  np.zeros(len(starts), np.int64), starts.astype(ldtype)[:, None]),
            range(h + 1, N), rows_phi, V, adj, ecost, et.CH.astype(np.int64), limit)
        heads = self._dedupe(heads, keep_charges=limit is not None, end="last")
        tails = self._dedupe(tails, keep_charges=limit is not None, end="first")
        info = {"split": h, "paths": (n1, n2), "unique": (len(heads), len(tails))}
        pairs = self._pairs(et, heads, tails, limit)
        info["pairs"] = pairs
        if pairs > self.max_pairs:
            raise BackendRefused(self._too_large(N, L, f"{pairs:,} compatible head-tail pairs "
                                                 f"(limit {self.max_pairs:,})"))
        best = self._join_error(et, heads, tails, limit, options, t0)
        if best is None:
            return Solution(Status.INFEASIBLE, info=info, message=(
                f"no legal level sequence of {N} steps ends inside the final box"
                + (f" with at most {limit} charge(s)" if limit is not None else "")))
        (hi_, ti), timed_out = best
        seq = np.concatenate([heads.levels[hi_, 1:], tails.levels[ti]]).astype(int)
        info["charges"] = et.charges(seq)
        status = Status.FEASIBLE if timed_out else Status.OPTIMAL
        return Solution(status, objective=float(et.sequence_error(seq)), levels=seq, info=info,
                        bound=None if timed_out else float(et.sequence_error(seq)),
                        message="time limit reached" if timed_out else "")

    @staticmethod
    def _too_large(N: int, L: int, what: str) -> str:
        return (f"enumeration too large for minimize error: {N} steps over {L} levels give "
                f"{what}; shorten the horizon or use `--backend osqp` (exact branch and bound)")

    @staticmethod
    def _groups(half: "_Half", end: np.ndarray, limit) -> dict:
        """(end level, charge count) -> indices of the paths of ``half``."""
        q = half.charges if limit is not None else np.zeros(len(half), np.int64)
        keys = np.stack([end.astype(np.int64), q], axis=1)
        uniq, inv = np.unique(keys, axis=0, return_inverse=True)
        inv = np.asarray(inv).ravel()
        return {(int(a), int(c)): np.flatnonzero(inv == i) for i, (a, c) in enumerate(uniq)}

    def _compatible(self, et, heads: "_Half", tails: "_Half", limit):
        """(head indices, tail indices) per compatible group pair: a legal join a -> b
        within the charge limit."""
        hg, tg = self._groups(heads, heads.last, limit), self._groups(tails, tails.first, limit)
        for (a, qa), H in hg.items():
            for (b, qb), T in tg.items():
                if not np.isfinite(et.legal_cost[a, b]):
                    continue
                if limit is not None and qa + et.CH[a, b] + qb > limit:
                    continue
                yield H, T

    def _pairs(self, et, heads, tails, limit) -> int:
        return int(sum(H.size * T.size for H, T in self._compatible(et, heads, tails, limit)))

    def _split(self, adj, init: int, N: int):
        """(h, heads, tails, levels reachable at step h) balancing the two halves."""
        L = len(adj)
        e_init = [int(i == init) for i in range(L)]
        best = None
        for h in range(0, N):
            n1 = _count_paths(adj, e_init, h)
            reach = self._reach(adj, init, h + 1)
            n2 = _count_paths(adj, [int(r) for r in reach], N - h - 1)
            key = (max(n1, n2), n1 + n2)
            if best is None or key < best[0]:
                best = (key, h, n1, n2, reach)
        return best[1:]

    def _join_error(self, et, heads: "_Half", tails: "_Half", limit, options, t0):
        """The (head, tail) pair of least error among those inside the boxes, or None;
        returns ((head, tail), timed_out)."""
        best_err, best = np.inf, None
        for H, T in self._compatible(et, heads, tails, limit):
            step = max(1, PAIR_BLOCK // max(1, T.size))
            Tc = tails.contrib[T]
            for s0 in range(0, H.size, step):
                if options.time_limit is not None and time.perf_counter() - t0 > options.time_limit:
                    return (best, True) if best is not None else None
                hb = H[s0:s0 + step]
                S = et.free + heads.contrib[hb][:, None, :] + Tc[None, :, :]
                err = np.where(et.inside(S), et.error(S), np.inf)
                j = int(np.argmin(err))
                if err.flat[j] < best_err:
                    best_err, best = float(err.flat[j]), (int(hb[j // T.size]), int(T[j % T.size]))
        return None if best is None else (best, False)

    @staticmethod
    def _reach(adj, init, steps) -> np.ndarray:
        L = len(adj)
        r = np.zeros(L, bool)
        r[init] = True
        A = np.array(adj, bool)
        for _ in range(steps):
            r = (r[:, None] & A).any(axis=0)
        return r

    @staticmethod
    def _enumerate(half: _Half, ks, Phi_r, V, adj, ecost, echarge, limit) -> _Half:
        """Extend every path by one legal step per k in ``ks``, vectorised per edge."""
        L = len(adj)
        edges = [(i, j) for i in range(L) for j in range(L) if adj[i][j]]
        for k in ks:
            last = half.last
            parts = []
            for i, j in edges:
                sel = np.flatnonzero(last == i)
                if not sel.size:
                    continue
                ch = half.charges[sel] + echarge[i, j]
                if limit is not None:
                    ok = ch <= limit
                    sel, ch = sel[ok], ch[ok]
                    if not sel.size:
                        continue
                parts.append((sel, j, ch, ecost[i, j]))
            if not parts:
                return half.take(np.zeros(0, np.int64))
            half = _Half(
                np.concatenate([half.contrib[s] + Phi_r[:, k] * V[j] for s, j, _, _ in parts]),
                np.concatenate([half.cost[s] + c for s, _, _, c in parts]),
                np.concatenate([ch for _, _, ch, _ in parts]),
                np.concatenate([
                    np.concatenate([half.levels[s], np.full((s.size, 1), j, half.levels.dtype)], axis=1)
                    for s, j, _, _ in parts
                ]),
            )
        return half

    @staticmethod
    def _dedupe(half: _Half, keep_charges: bool, end: str) -> _Half:
        """Merge paths with identical (end level, [charges,] contribution), keeping the
        cheapest (then fewest charges). The join only sees these quantities."""
        if len(half) <= 1:
            return half
        endlv = half.last if end == "last" else half.first
        # cheap screen: identical keys have identical hashes; distinct hashes everywhere
        # (the usual case, generic Phi) means nothing to merge
        w = np.random.default_rng(12345).uniform(1.0, 2.0, half.contrib.shape[1])
        hkey = half.contrib @ w + endlv * np.pi
        if keep_charges:
            hkey = hkey + half.charges * np.e
        hs = np.sort(hkey)
        if not np.any(hs[1:] == hs[:-1]):
            return half
        cols = [half.contrib[:, d] for d in range(half.contrib.shape[1])[::-1]]
        order = np.lexsort([half.charges, half.cost] + cols + ([half.charges] if keep_charges else [])
                           + [endlv.astype(np.int64)])
        # keys sorted; the first of each run is the cheapest
        key = np.column_stack([endlv.astype(float)[order], half.contrib[order]]
                              + ([half.charges[order].astype(float)] if keep_charges else []))
        new = np.ones(len(order), bool)
        new[1:] = np.any(key[1:] != key[:-1], axis=1)
        return half.take(order[new])

    @staticmethod
    def _widening(err: np.ndarray, width: np.ndarray, tol: np.ndarray) -> float:
        """Smallest factor f over the rows of ``err`` (deviation from the box centre per
        final row) such that every |err| <= f * tolerance + tol."""
        excess = np.abs(err) - tol
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(width > 0, excess / np.where(width > 0, width, 1.0),
                         np.where(excess <= 0, 0.0, np.inf))
        return float(f.max(axis=1).min())

    def _join(self, task, heads, tails, free_r, centre, half, lo_b, hi_b, tol, ecost, echarge,
              limit, levels, options, t0, info) -> Solution:
        from scipy.spatial import cKDTree

        m = len(centre)
        # a tree of tails per (first level b, charge count q)
        groups = {}
        qkey = tails.charges if limit is not None else np.zeros(len(tails), np.int64)
        for b in np.unique(tails.first):
            for q in np.unique(qkey[tails.first == b]):
                idx = np.flatnonzero((tails.first == b) & (qkey == q))
                idx = idx[np.argsort(tails.cost[idx], kind="stable")]
                pts = tails.contrib[idx] / half if m else np.zeros((idx.size, 0))
                groups[(int(b), int(q))] = (idx, tails.cost[idx][0], cKDTree(pts) if m else None)

        # lower bound per head: own cost + cheapest join into any compatible tree
        a = heads.last.astype(np.int64)
        lb = np.full(len(heads), np.inf)
        for (b, q), (idx, cmin, _) in groups.items():
            c = heads.cost + ecost[a, b] + cmin
            if limit is not None:
                c = np.where(heads.charges + echarge[a, b] + q <= limit, c, np.inf)
            lb = np.minimum(lb, c)
        order = np.argsort(lb, kind="stable")
        order = order[np.isfinite(lb[order])]
        target = centre - free_r  # c_head + c_tail must lie within half of this
        r = 1.0 + 1e-12
        near = np.inf  # smallest widening of the tolerances that would fit, for the message
        width = (hi_b - lo_b) / 2  # the user's tolerances

        best_cost, best = np.inf, None
        start, batch = 0, 16
        while start < len(order) and lb[order[start]] < best_cost:
            if options.time_limit is not None and time.perf_counter() - t0 > options.time_limit:
                return self._finish(task, best, best_cost, levels, heads, tails, dict(info, limit="time"),
                                    status=Status.FEASIBLE if best else Status.TIME_LIMIT,
                                    message="time limit reached")
            blk = order[start:start + batch]
            blk = blk[lb[blk] < best_cost]
            start += batch
            batch = min(2 * batch, 1 << 16)
            for (b, q), (idx, cmin, tree) in groups.items():
                c_join = heads.cost[blk] + ecost[a[blk], b]
                ok = np.isfinite(c_join) & (c_join + cmin < best_cost)
                if limit is not None:
                    ok &= heads.charges[blk] + echarge[a[blk], b] + q <= limit
                sub, c_join = blk[ok], c_join[ok]
                if not sub.size:
                    continue
                if m:  # nearest tail of each head (C speed): drop heads with none in reach
                    d, j = tree.query((target - heads.contrib[sub]) / half, k=1, p=np.inf)
                    out = d > r
                    if out.any() and best is None:
                        near = min(near, self._widening(
                            heads.contrib[sub[out]] + tails.contrib[idx[j[out]]] - target, width, tol))
                    sub, c_join = sub[~out], c_join[~out]
                    if not sub.size:
                        continue
                # probe: the K cheapest tails of the group, checked for all heads at once;
                # a hit is that head's best tail in this group (tails sorted by cost)
                K = min(self.probe, idx.size)
                pk = idx[:K]
                fit = np.all(np.abs(heads.contrib[sub][:, None, :] + tails.contrib[pk][None, :, :]
                                    - target) <= half, axis=2)
                hit = fit.any(axis=1)
                if hit.any():
                    first = np.argmax(fit[hit], axis=1)
                    tot = c_join[hit] + tails.cost[pk[first]]
                    w = int(np.argmin(tot))
                    if tot[w] < best_cost:
                        best_cost, best = float(tot[w]), (int(sub[hit][w]), int(pk[first[w]]))
                rest = ~hit
                if K < idx.size:
                    rest &= c_join + tails.cost[idx[K]] < best_cost
                else:
                    rest[:] = False
                sub, c_join = sub[rest], c_join[rest]
                if not sub.size:
                    continue
                if m == 0:
                    found = [[0]] * sub.size
                else:
                    qpts = (target - heads.contrib[sub]) / half
                    found = tree.query_ball_point(qpts, r, p=np.inf)
                for hi_, cj, lst in zip(sub, c_join, found):
                    if not lst or cj + tails.cost[idx[min(lst)]] >= best_cost:
                        continue
                    for t in sorted(lst):
                        ti = idx[t]
                        total = cj + tails.cost[ti]
                        if total >= best_cost:
                            break
                        s = heads.contrib[hi_] + tails.contrib[ti]
                        if np.all(np.abs(s - target) <= half):
                            best_cost, best = total, (hi_, ti)
                            break
        if best is None:
            info["tolerance_factor_needed"] = near
            msg = (f"no legal level sequence of {task.steps} steps ends inside the final box "
                   f"({info['paths'][0]:,} x {info['paths'][1]:,} half paths examined"
                   + (f", at most {limit} charge(s)" if limit is not None else "") + ")")
            if np.isfinite(near):
                msg += (f"; the closest one would fit if every final tolerance were "
                        f"{near:.4g} times wider")
            return Solution(Status.INFEASIBLE, message=msg, info=info)
        return self._finish(task, best, best_cost, levels, heads, tails, info, Status.OPTIMAL, "")

    @staticmethod
    def _finish(task, best, best_cost, levels, heads, tails, info, status, message) -> Solution:
        if best is None:
            return Solution(status, message=message, info=info)
        hi_, ti = best
        seq = np.concatenate([heads.levels[hi_, 1:], tails.levels[ti]]).astype(int)
        # the objective of the returned sequence itself, summed step by step
        prev, cost, charges = levels.index(task.initial_level), 0.0, 0
        pos_edges = {(i, j): d for i, j, d in task.edges()}
        for lv in seq:
            d = pos_edges[(prev, int(lv))]
            cost += task.step_cost(d, int(lv))
            charges += int(d.get("charges", 0))
            prev = int(lv)
        info = dict(info, charges=charges, join_cost=float(best_cost))
        return Solution(status, objective=cost, levels=seq, message=message, info=info)

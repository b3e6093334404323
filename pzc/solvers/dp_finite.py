"""Exact meet-in-the-middle search for finite-state switched tasks (thesis 2.4).

Accepts: a :class:`~pzc.task.switched.SwitchedTask` with ``is_finite_state`` (every
A_m = 0: a level circuit, thesis Case 1, or a mode circuit whose modes all set constant
node voltages), objective "energy", "switches" or "error", optional charge limit; the
final lines of every load (the actuators and the robust scenario loads, eq 2.14) must
hold. Objective "final" goes to the circuit DP (:mod:`pzc.solvers.dp_circuit`).

Produces: a :class:`~pzc.ir.Solution` with ``levels`` (mode index per step),
``objective`` (J, a number of switches, or the weighted squared final error) and status
OPTIMAL or INFEASIBLE.

Method. With A_m = 0 the node voltages of step k are the values b_m of the mode chosen at
k (:meth:`SwitchedTask.mode_values`), so the final signals are affine in the mode
sequence, ``s_r(N) = free_r + sum_k Phi[r, k] b_{m_k}[node_r]`` (eq 2.7), and the cost is
a sum of per-edge costs: entering b from a costs the edge constant, the state part at
c = b_a and b's hold (:meth:`SwitchedTask.step_energy`; step 0 starts from c0). A
sequence splits at step ``h`` into a head (steps ``0..h-1``, starting from the initial
mode) and a tail (steps ``h..N-1``) joined by one transition ``a -> b``. Both halves are
enumerated over the *legal* paths only (mode graph and guards), as numpy arrays extended
one step at a time, giving (contribution, cost, charges, end mode) per path; identical
points are merged. The box ``lo <= free + c_head + c_tail <= hi`` becomes, after scaling
each row by its half-width, an infinity-norm ball of radius 1, so the tails are put in
one ``scipy.spatial.cKDTree`` per (first mode, charge count) and each head asks its tree
for every tail in reach (``query_ball_point``, p=inf). Heads are taken in increasing
order of a lower bound (head cost + cheapest join + cheapest tail), in growing batches;
the search stops as soon as the bound reaches the incumbent, which is then optimal.
Tails inside a tree are sorted by cost, so the cheapest reachable one is the smallest
index returned.

Feasibility tolerance: the rule of :mod:`pzc.solvers.exact` (``REL_TOL`` of the box, or
of the signal's largest possible magnitude for a box ``[0, 0]``).

Limits: each half holds up to ``max_half_paths`` legal paths (default 2^22, counted
exactly by powers of the adjacency matrix before anything is built); larger tasks are
refused with the count and a pointer to ``--backend highs``.

``minimize error`` (the weighted squared final error, eq 2.9 with weights / eq 4.17) has
no per-step cost, so the bound-ordered join above cannot prune; it is solved exactly by
the same split with an exhaustive join instead (:meth:`MeetInTheMiddle._solve_error`):
heads and tails are grouped by (end mode, charge count), every compatible pair is
evaluated vectorised in blocks -- hard boxes checked with the tolerance rule above,
error summed per pair (:class:`~pzc.solvers.final_error.FinalError`) -- and the least
error wins (ties: the first in a fixed order). Refused above ``max_pairs`` head-tail
pairs (default 2^26, about a second per 2^24 pairs); the optimum's error is recomputed
from the sequence on the linear map.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pzc.ir import Solution, Status
from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.solvers.exact import FinalRows, check_initial_mode, empty_box, final_tolerance, sequence_word
from pzc.task.switched import Objective, SwitchedTask
from pzc.util.blas import in_one_blas_thread

SOLVER_NAME = "meet-in-the-middle"
DEFAULT_MAX_HALF_PATHS = 2**22
DEFAULT_MAX_PAIRS = 2**26  # minimize error: head-tail pairs of the exhaustive join
PAIR_BLOCK = 2**20  # pairs evaluated per numpy block


def accepts(task: SwitchedTask) -> bool:
    """Finite-state tasks whose objective is a sum over the steps or the final error."""
    return task.is_finite_state and task.objective is not Objective.FINAL_NODE


@dataclass
class _Half:
    """A set of paths: contributions (P, R), cost (P,), charges (P,), modes (P, len)."""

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


@dataclass
class _Automaton:
    """The task's transitions as arrays over its M modes plus a virtual start, index M:
    the initial mode with the state c0. Step 0 leaves the start (its costs and guards
    are those of the initial mode's edges at c0); later steps leave a mode m, whose state
    is its value b_m. Nothing enters the start."""

    adj: list  # (M+1) x (M+1) of 0/1: b may follow a
    cost: np.ndarray  # (M+1, M+1): the objective of one step along the edge, inf where illegal
    charges: np.ndarray  # (M+1, M+1) int64: the edge closes the supply switch (eq 3.21)
    values: np.ndarray  # (M+1, R): the voltage each mode puts on each final row's node

    @property
    def start(self) -> int:
        return len(self.adj) - 1

    @property
    def n_modes(self) -> int:
        return len(self.adj) - 1


def _automaton(task: SwitchedTask, rows: FinalRows) -> _Automaton:
    M = len(task.modes)
    mode_values = task.mode_values()
    init = task.mode_index(task.initial_mode)
    adj = [[0] * (M + 1) for _ in range(M + 1)]
    cost = np.full((M + 1, M + 1), np.inf)
    charges = np.zeros((M + 1, M + 1), dtype=np.int64)
    for a, b, d in task.edges():
        for src, c_prev in [(a, mode_values[a])] + ([(M, task.c0)] if a == init else []):
            if not task.modes[b].allows(c_prev):
                continue
            adj[src][b] = 1
            charges[src, b] = int(d["charges"])
            if task.objective == "switches":
                cost[src, b] = float(d["switch"])
            elif task.objective == "error":
                cost[src, b] = 0.0  # no per-step part: see FinalError
            else:
                cost[src, b] = task.step_energy(a, b, c_prev)
    values = np.zeros((M + 1, len(rows)))
    values[:M] = mode_values[:, rows.nodes]
    return _Automaton(adj, cost, charges, values)


def _count_paths(adj: list[list[int]], start: list[int], length: int) -> int:
    """Number of legal paths with ``length`` transitions from the ``start`` vector
    (exact Python integers: counts beyond 2^63 must not overflow)."""
    v = list(start)
    L = len(adj)
    for _ in range(length):
        v = [sum(v[i] * adj[i][j] for i in range(L)) for j in range(L)]
    return sum(v)


def _reach(adj, init, steps) -> np.ndarray:
    L = len(adj)
    r = np.zeros(L, bool)
    r[init] = True
    A = np.array(adj, bool)
    for _ in range(steps):
        r = (r[:, None] & A).any(axis=0)
    return r


def _split(adj, init: int, N: int):
    """(h, heads, tails, modes reachable at step h) balancing the two halves (N >= 1)."""
    L = len(adj)
    e_init = [int(i == init) for i in range(L)]
    best = None
    for h in range(0, N):
        n1 = _count_paths(adj, e_init, h)
        reach = _reach(adj, init, h + 1)
        n2 = _count_paths(adj, [int(r) for r in reach], N - h - 1)
        key = (max(n1, n2), n1 + n2)
        if best is None or key < best[0]:
            best = (key, h, n1, n2, reach)
    return best[1:]


def signal_ranges(task: SwitchedTask, rows: FinalRows, au: _Automaton) -> np.ndarray:
    """(R, 2): the exact min and max of each final row's signal at step N over all legal
    sequences (charge limit ignored). The signal is linear in the per-step node values
    (eq 2.7), so a backward dynamic program over the transitions gives both exactly."""
    L = len(au.adj)
    succ = [[b for b in range(L) if au.adj[a][b]] for a in range(L)]
    out = np.empty((len(rows), 2))
    for r in range(len(rows)):
        phi, V = rows.Phi[r], au.values[:, r]
        lo_next, hi_next = np.zeros(L), np.zeros(L)  # value-to-go after the last step
        for k in range(task.steps - 1, -1, -1):
            lo_in, hi_in = phi[k] * V + lo_next, phi[k] * V + hi_next  # entering b at k
            lo_next = np.array([min((lo_in[b] for b in succ[a]), default=np.inf) for a in range(L)])
            hi_next = np.array([max((hi_in[b] for b in succ[a]), default=-np.inf) for a in range(L)])
        out[r] = rows.free[r] + lo_next[au.start], rows.free[r] + hi_next[au.start]
    return out


def _empty_box_message(bad) -> str:
    return f"empty final box for {', '.join(ld.plant.signal_names[r.signal] for ld, r in bad)}"


class MeetInTheMiddle:
    """The search with its deterministic budgets (see the module docstring)."""

    def __init__(self, max_half_paths: int = DEFAULT_MAX_HALF_PATHS, probe: int = 8,
                 max_pairs: int = DEFAULT_MAX_PAIRS):
        self.max_half_paths = int(max_half_paths)
        self.max_pairs = int(max_pairs)
        self.probe = int(probe)  # cheapest tails checked directly before the tree query

    @in_one_blas_thread
    def solve(self, task: SwitchedTask, options: SolveOptions) -> Solution:
        assert accepts(task), f"task '{task.name}' is not for the meet-in-the-middle search"
        t0 = time.perf_counter()
        check_initial_mode(task)
        if task.objective == "error":
            sol = self._solve_error(task, options, t0)
        else:
            sol = self._solve(task, options, t0)
        sol.solver = SOLVER_NAME
        sol.solve_s = time.perf_counter() - t0
        return sol

    # ------------------------------------------------------------------ the method

    def _solve(self, task: SwitchedTask, options: SolveOptions, t0: float) -> Solution:
        L, N = len(task.modes), int(task.steps)
        early = empty_box(task, _empty_box_message)
        if early is not None:
            return early
        rows = FinalRows.of(task)
        au = _automaton(task, rows)
        start, V = au.start, au.values
        limit = task.charge_limit
        lo, hi = rows.lo, rows.hi
        free_r, Phi_r = rows.free, rows.Phi
        vmax = np.abs(V[:L]).max(axis=0) if L else np.zeros(len(rows))
        scale = np.abs(free_r) + np.abs(Phi_r).sum(axis=1) * vmax
        tol = final_tolerance(lo, hi, scale)
        centre = (lo + hi) / 2
        half = (hi - lo) / 2 + tol  # accepted half-width per row
        half = np.where(half > 0, half, np.finfo(float).tiny)

        # quick proof of infeasibility: the exact range of each final signal over all
        # legal sequences (a DP over the transitions)
        if N:
            ranges = signal_ranges(task, rows, au)
            rng_lo, rng_hi = ranges[:, 0], ranges[:, 1]
            miss = [i for i in range(len(rows)) if rng_hi[i] < lo[i] - tol[i] or rng_lo[i] > hi[i] + tol[i]]
            if miss:
                parts = [f"{rows.labels[i]} can only reach [{rng_lo[i]:.6g}, {rng_hi[i]:.6g}] "
                         f"{rows.units[i]} in {N} steps, the box asks for "
                         f"[{lo[i]:.6g}, {hi[i]:.6g}]" for i in miss]
                return Solution(Status.INFEASIBLE, message="; ".join(parts),
                                info={"reachable_range": (rng_lo.tolist(), rng_hi.tolist())})

        if N == 0:  # no steps: the free response alone must fit
            info = {"split": 0, "paths": (1, 1), "tolerance": tol.tolist()}
            if np.all(np.abs(free_r - centre) <= half):
                return Solution(Status.OPTIMAL, objective=0.0, levels=np.zeros(0, int), info=info)
            return Solution(Status.INFEASIBLE, message="the free response misses the final box",
                            info=info)

        # choose the split h that balances the two halves, refuse when too large
        h, n1, n2, reach_h = _split(au.adj, start, N)
        if max(n1, n2) > self.max_half_paths:
            raise BackendRefused(
                f"enumeration too large: {N} steps over {L} {sequence_word(task)}s give "
                f"{max(n1, n2):,} legal paths in one half of the meet-in-the-middle split (limit "
                f"{self.max_half_paths:,}, about 2^{int(np.log2(self.max_half_paths))}); "
                f"shorten the horizon or use `--backend highs`"
            )
        heads, tails = self._halves(au, h, N, reach_h, Phi_r, limit)
        info = {"split": h, "paths": (n1, n2), "tolerance": tol.tolist(),
                "unique": (len(heads), len(tails))}
        return self._join(task, au, heads, tails, free_r, centre, half, lo, hi, tol, limit,
                          options, t0, info)

    def _halves(self, au: _Automaton, h: int, N: int, reach_h, Phi_r, limit):
        """Heads (steps 0..h-1 from the start, which stays their column 0, so their last
        mode is the join's a) and tails (steps h..N-1), each with identical points merged."""
        L = len(au.adj)
        ldtype = np.uint8 if L < 256 else np.int32
        R = Phi_r.shape[0]
        heads = self._enumerate(
            _Half(np.zeros((1, R)), np.zeros(1), np.zeros(1, np.int64), np.full((1, 1), au.start, ldtype)),
            range(0, h), Phi_r, au, limit)
        starts = np.flatnonzero(reach_h)
        tails = self._enumerate(
            _Half(Phi_r[:, h][None, :] * au.values[starts], np.zeros(len(starts)),
                  np.zeros(len(starts), np.int64), starts.astype(ldtype)[:, None]),
            range(h + 1, N), Phi_r, au, limit)
        heads = self._dedupe(heads, keep_charges=limit is not None, end="last")
        tails = self._dedupe(tails, keep_charges=limit is not None, end="first")
        return heads, tails

    # ------------------------------------------------------------- minimize error

    def _solve_error(self, task: SwitchedTask, options: SolveOptions, t0: float) -> Solution:
        """Exact least weighted final error: split, enumerate both halves, exhaustive join."""
        from pzc.solvers.final_error import FinalError

        et = FinalError(task)
        rows = FinalRows.of(task)
        au = _automaton(task, rows)
        L, N = len(task.modes), int(task.steps)
        limit = task.charge_limit
        if N == 0:
            s = et.free
            if not et.inside(s[None, :])[0]:
                return Solution(Status.INFEASIBLE, message="the free response misses the final box")
            return Solution(Status.OPTIMAL, objective=float(et.error(s[None, :])[0]),
                            levels=np.zeros(0, int), info={"pairs": 0})
        h, n1, n2, reach = _split(au.adj, au.start, N)
        if max(n1, n2) > self.max_half_paths:
            raise BackendRefused(self._too_large(task, f"{max(n1, n2):,} legal paths in one half "
                                                       f"(limit {self.max_half_paths:,})"))
        heads, tails = self._halves(au, h, N, reach, et.Phi, limit)
        info = {"split": h, "paths": (n1, n2), "unique": (len(heads), len(tails))}
        pairs = self._pairs(au, heads, tails, limit)
        info["pairs"] = pairs
        if pairs > self.max_pairs:
            raise BackendRefused(self._too_large(task, f"{pairs:,} compatible head-tail pairs "
                                                       f"(limit {self.max_pairs:,})"))
        best = self._join_error(et, au, heads, tails, limit, options, t0)
        if best is None:
            return Solution(Status.INFEASIBLE, info=info, message=(
                f"no legal {sequence_word(task)} sequence of {N} steps ends inside the final box"
                + (f" with at most {limit} charge(s)" if limit is not None else "")))
        (hi_, ti), timed_out = best
        seq = np.concatenate([heads.levels[hi_, 1:], tails.levels[ti]]).astype(int)
        info["charges"] = et.charges(seq)
        status = Status.FEASIBLE if timed_out else Status.OPTIMAL
        return Solution(status, objective=float(et.sequence_error(seq)), levels=seq, info=info,
                        bound=None if timed_out else float(et.sequence_error(seq)),
                        message="time limit reached" if timed_out else "")

    @staticmethod
    def _too_large(task: SwitchedTask, what: str) -> str:
        return (f"enumeration too large for minimize error: {task.steps} steps over "
                f"{len(task.modes)} {sequence_word(task)}s give {what}; shorten the horizon or "
                f"use `--backend osqp` (exact branch and bound)")

    @staticmethod
    def _groups(half: "_Half", end: np.ndarray, limit) -> dict:
        """(end mode, charge count) -> indices of the paths of ``half``."""
        q = half.charges if limit is not None else np.zeros(len(half), np.int64)
        keys = np.stack([end.astype(np.int64), q], axis=1)
        uniq, inv = np.unique(keys, axis=0, return_inverse=True)
        inv = np.asarray(inv).ravel()
        return {(int(a), int(c)): np.flatnonzero(inv == i) for i, (a, c) in enumerate(uniq)}

    def _compatible(self, au: _Automaton, heads: "_Half", tails: "_Half", limit):
        """(head indices, tail indices) per compatible group pair: a legal join a -> b
        within the charge limit."""
        hg, tg = self._groups(heads, heads.last, limit), self._groups(tails, tails.first, limit)
        for (a, qa), H in hg.items():
            for (b, qb), T in tg.items():
                if not au.adj[a][b]:
                    continue
                if limit is not None and qa + au.charges[a, b] + qb > limit:
                    continue
                yield H, T

    def _pairs(self, au, heads, tails, limit) -> int:
        return int(sum(H.size * T.size for H, T in self._compatible(au, heads, tails, limit)))

    def _join_error(self, et, au, heads: "_Half", tails: "_Half", limit, options, t0):
        """The (head, tail) pair of least error among those inside the boxes, or None;
        returns ((head, tail), timed_out)."""
        best_err, best = np.inf, None
        for H, T in self._compatible(au, heads, tails, limit):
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
    def _enumerate(half: _Half, ks, Phi_r, au: _Automaton, limit) -> _Half:
        """Extend every path by one legal step per k in ``ks``, vectorised per edge."""
        adj, V = au.adj, au.values
        L = len(adj)
        edges = [(i, j) for i in range(L) for j in range(L) if adj[i][j]]
        for k in ks:
            last = half.last
            parts = []
            for i, j in edges:
                sel = np.flatnonzero(last == i)
                if not sel.size:
                    continue
                ch = half.charges[sel] + au.charges[i, j]
                if limit is not None:
                    ok = ch <= limit
                    sel, ch = sel[ok], ch[ok]
                    if not sel.size:
                        continue
                parts.append((sel, j, ch, au.cost[i, j]))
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
        """Merge paths with identical (end mode, [charges,] contribution), keeping the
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

    def _join(self, task, au, heads, tails, free_r, centre, half, lo_b, hi_b, tol,
              limit, options, t0, info) -> Solution:
        from scipy.spatial import cKDTree

        ecost, echarge = au.cost, au.charges
        m = len(centre)
        # a tree of tails per (first mode b, charge count q)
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
                return self._finish(au, best, best_cost, heads, tails, dict(info, limit="time"),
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
            boxes = "the final box" if len(task.loads) == 1 else "every final box"
            msg = (f"no legal {sequence_word(task)} sequence of {task.steps} steps ends inside "
                   f"{boxes} ({info['paths'][0]:,} x {info['paths'][1]:,} half paths examined"
                   + (f", at most {limit} charge(s)" if limit is not None else "") + ")")
            if np.isfinite(near):
                msg += (f"; the closest one would fit if every final tolerance were "
                        f"{near:.4g} times wider")
            return Solution(Status.INFEASIBLE, message=msg, info=info)
        return self._finish(au, best, best_cost, heads, tails, info, Status.OPTIMAL, "")

    @staticmethod
    def _finish(au, best, best_cost, heads, tails, info, status, message) -> Solution:
        if best is None:
            return Solution(status, message=message, info=info)
        hi_, ti = best
        seq = np.concatenate([heads.levels[hi_, 1:], tails.levels[ti]]).astype(int)
        # the objective of the returned sequence itself, summed step by step
        prev, cost, charges = au.start, 0.0, 0
        for lv in seq:
            cost += au.cost[prev, int(lv)]
            charges += int(au.charges[prev, int(lv)])
            prev = int(lv)
        info = dict(info, charges=charges, join_cost=float(best_cost))
        return Solution(status, objective=float(cost), levels=seq, message=message, info=info)

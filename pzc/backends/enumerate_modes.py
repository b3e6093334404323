"""Exact search over mode sequences of a circuit with a continuous state (thesis Case 2).

Accepts: a :class:`~pzc.compiler.modes.ModeTask` (affine modes with guards, a mode
graph, loads with final boxes, objective "energy" in either convention, "final" or
"switches", optional limit on closings of the supply switch).

Produces: a :class:`~pzc.ir.Solution` with ``levels`` (mode index per step),
``objective`` in physical units (J, V or a count), status OPTIMAL or INFEASIBLE, and
``info`` with the search statistics and ``certified`` (True: optimality is proven).
Nothing else is ever returned: when the state budget or the time limit runs out the
search raises :class:`~pzc.backends.base.BackendRefused`.

Method: a forward dynamic program over the steps. A state after k steps is

    (circuit state c(k-1), class of the previous mode, closings used, per-load
     contribution of the inputs so far to the final signals)

where the final signals are affine in the node inputs, s_l(N) = S A^N x0 +
sum_k Phi_l[:, k] c_node(l)(k) (eq 2.7), so the partial sum *is* the actuator state as
far as the future is concerned. The class of a mode is what of it the future can see:
its successor set in the graph, whether it is a charge mode (only with a charge limit),
and the mode itself for the "switches" objective. States with identical keys (c and
contributions rounded far below the acceptance tolerance) have the same futures and
are merged, keeping the best objective so far ("final": the past costs nothing, so they
merge outright).

Every new state is then bounded by interval reasoning from its own c: boxes of the
circuit state per previous mode are pushed through the mode graph for the remaining
steps (guards ignored, charge modes only from charge modes when no closing is left),
which bounds every later node voltage. That gives (a) the range of each final signal
still reachable, so states whose box cannot be hit are dropped, and (b) an optimistic
bound on the objective: the last value of the objective node, or the energy so far plus
a lower bound of the energy still to draw (the cheapest step costs over the boxes, plus
one charging if the box cannot be hit without closing the supply again). States that
cannot beat the incumbent are dropped (branch and bound). The incumbent comes from a
narrow beam run of the same search first; the exact run then proves it or improves it.

Feasibility tolerance: the rule of :mod:`pzc.backends.enumerate` (``REL_TOL`` relative
to the box, or to the signal's largest magnitude for a box ``[0, 0]``). The returned
sequence is re-run with :meth:`ModeTask.run` and re-checked against that rule.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from pzc.backends.base import BackendRefused, SolveOptions
from pzc.compiler.modes import ModeTask
from pzc.ir import Solution, Status

REL_TOL = 1e-9  # as in pzc.backends.enumerate
DEFAULT_MAX_STATES = 1_000_000  # live states in one step of the dynamic program
DEFAULT_MAX_EXPANDED = 30_000_000  # children generated over the whole search
SOLVER_NAME = "enumerate (exact DP)"
BEAM_WIDTHS = (64, 256)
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


def _runs(key: np.ndarray, perm: np.ndarray) -> np.ndarray:
    """Mask over ``perm`` (rows sorted by hash): True where a row starts a new key. Only
    rows with identical keys are ever put in one run (a hash collision merely splits)."""
    ks = key[perm]
    new = np.ones(len(perm), bool)
    if len(perm) > 1:
        new[1:] = np.any(ks[1:] != ks[:-1], axis=1)
    return new


def _first_of_runs(key: np.ndarray, rank: Optional[np.ndarray]) -> np.ndarray:
    """Indices of one row per distinct key: the smallest ``rank`` (then the first)."""
    h = _row_hash(key)
    perm = np.lexsort((rank, h)) if rank is not None else np.argsort(h, kind="stable")
    return perm[_runs(key, perm)]


def _group_index(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(representative row per group of identical keys, group number of every row)."""
    perm = np.argsort(_row_hash(key), kind="stable")
    new = _runs(key, perm)
    gid = np.cumsum(new) - 1
    inv = np.empty(len(perm), np.int64)
    inv[perm] = gid
    return perm[new], inv


def _close(a: np.ndarray, b: np.ndarray, q: float) -> bool:
    """Equal infinities (empty boxes) and finite entries within q."""
    fin = np.isfinite(a) & np.isfinite(b)
    d = np.abs(np.where(fin, a, 0.0) - np.where(fin, b, 0.0))
    return bool(np.all((a == b) | (fin & (d <= q))))


def _inside(tlo, thi, wlo, whi) -> bool:
    """Every box (tlo, thi) empty or inside (wlo, whi), per mode and group."""
    empty = np.any(tlo > thi, axis=-1)
    inside = np.all((tlo >= wlo) & (thi <= whi), axis=-1)
    return bool(np.all(empty | inside))


class _Refused(Exception):
    """Internal: budget exhausted (raised as BackendRefused by the caller, with numbers)."""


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


def _prepare(task: ModeTask) -> _Prep:
    M, N = len(task.modes), int(task.steps)
    A = np.array([m.A for m in task.modes], dtype=float).reshape(M, task.n_nodes, task.n_nodes)
    b = np.array([m.b for m in task.modes], dtype=float).reshape(M, task.n_nodes)
    succ = task.successors()
    preds = [[p for p in range(M) if m in succ[p]] for m in range(M)]
    is_charge = np.array([task.is_charge(m) for m in range(M)], bool)
    limit = task.charge_limit
    keys, cls = {}, np.empty(M, np.int64)
    for m in range(M):
        key = (tuple(succ[m]), bool(is_charge[m]) if limit is not None else False,
               m if task.objective == "switches" else -1)
        cls[m] = keys.setdefault(key, len(keys))

    phis, frees = task.input_maps(), task.free_responses()
    nodes, Phi, free, lo, hi = [], [], [], [], []
    for load, phi, fr in zip(task.loads, phis, frees):
        for row in load.final:
            nodes.append(load.node)
            Phi.append(phi[row.signal] if N else np.zeros(0))
            free.append(fr[row.signal])
            lo.append(row.lo)
            hi.append(row.hi)
    R = len(nodes)
    Phi = np.array(Phi, dtype=float).reshape(R, N)
    free, lo, hi = (np.array(v, dtype=float).reshape(R) for v in (free, lo, hi))
    vscale = max(1.0, abs(task.supply), float(np.abs(task.c0).max()) if task.n_nodes else 0.0)
    scale = np.abs(free) + np.abs(Phi).sum(axis=1) * vscale
    tol = REL_TOL * np.maximum(np.abs(lo), np.abs(hi))
    tol = np.where(tol > 0, tol, REL_TOL * scale)
    tol = np.where(tol > 0, tol, REL_TOL)
    slack = tol + 1e-12 * np.maximum(scale, 1.0)
    if task.objective == "energy":
        obj_scale = float(np.max(task.capacitances)) * task.supply**2 if task.n_nodes else 1.0
    elif task.objective == "final":
        obj_scale = vscale
    else:
        obj_scale = 1.0
    obj_scale = obj_scale if obj_scale > 0 else 1.0
    pred_mask = np.zeros((M, M), bool)
    for a_, ss in enumerate(succ):
        pred_mask[a_, ss] = True
    return _Prep(M, A, b, np.clip(A, 0, None), np.clip(A, None, 0), succ, preds, is_charge, pred_mask,
                 cls, np.array(nodes, np.int64), Phi, free, lo, hi, tol, slack,
                 1e-10 * vscale, 1e-3 * tol, limit, -1.0 if task.sense == "maximize" else 1.0,
                 obj_scale)


def _cost_lb(task: ModeTask, m: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Lower bound of the supply energy of entering mode m from any c_prev in [lo, hi]."""
    out = np.zeros(lo.shape[0])
    vs = task.supply
    for i in task.modes[m].supplied:
        C = float(task.capacitances[i])
        if task.energy_convention == "quadratic":
            out += C * (vs**2 - np.maximum(lo[:, i] ** 2, hi[:, i] ** 2))
        else:
            out += C * vs * (vs - hi[:, i])
    return out


class _Search:
    def __init__(self, task: ModeTask, options: SolveOptions, max_states: int,
                 max_expanded: int, t0: float):
        self.task, self.options, self.t0 = task, options, t0
        self.p = _prepare(task)
        self.max_states, self.max_expanded = int(max_states), int(max_expanded)
        self.box_cache = {}
        self.q_box = 1e-6 * max(1.0, abs(task.supply), float(np.abs(task.c0).max()) if task.n_nodes else 0.0)
        self.expanded = 0
        self.stats = {"states": 0, "merged": 0, "pruned_unreachable": 0, "pruned_bound": 0,
                      "guard_blocked": 0}

    # ---------------------------------------------------------------- bounds
    def _boxes(self, c, prev, allow, steps):
        """Hull boxes of the circuit state after t = 0..steps further steps from point c
        with previous mode ``prev`` (relaxation: guards ignored; a charge mode is entered
        from a non-charge mode only where ``allow``). Returns lo, hi of shape
        (steps+1, G, n). Results are cached per (c, prev, allow): the boxes do not depend
        on the step the state is at, only on how many steps remain."""
        G, n = c.shape
        keys = np.column_stack([np.round(c / self.p.q_c).astype(np.int64), prev, allow])
        keys = [r.tobytes() for r in keys]
        miss = [i for i, kb in enumerate(keys)
                if kb not in self.box_cache or self.box_cache[kb][0].shape[0] < steps + 1]
        if miss:
            mi = np.array(miss)
            lo, hi = self._boxes_now(c[mi], prev[mi], allow[mi], steps)
            for j, i in enumerate(miss):
                self.box_cache[keys[i]] = (lo[:, j], hi[:, j])
        H_lo = np.stack([self.box_cache[kb][0][:steps + 1] for kb in keys], axis=1)
        H_hi = np.stack([self.box_cache[kb][1][:steps + 1] for kb in keys], axis=1)
        return H_lo, H_hi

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
        P = p.pred_mask  # (M from, M to)
        split = not bool(np.all(allow))
        # charge targets without a closing left are entered from charge modes only
        P_nc = P & p.is_charge[:, None] if split else None
        ch_t = p.is_charge if split else None

        def step(lo, hi):
            # hull over the predecessors of every target mode: (M to, G, n)
            a = np.where(P.T[:, :, None, None], lo[None], inf).min(axis=1)
            z = np.where(P.T[:, :, None, None], hi[None], -inf).max(axis=1)
            if split:
                a2 = np.where(P_nc.T[:, :, None, None], lo[None], inf).min(axis=1)
                z2 = np.where(P_nc.T[:, :, None, None], hi[None], -inf).max(axis=1)
                use2 = ch_t[:, None] & ~allow[None, :]  # (M, G)
                a = np.where(use2[:, :, None], a2, a)
                z = np.where(use2[:, :, None], z2, z)
            ne = np.all(a <= z, axis=2)  # (M, G)
            af = np.where(ne[:, :, None], a, 0.0)
            zf = np.where(ne[:, :, None], z, 0.0)
            l2 = np.einsum("mij,mgj->mgi", p.Apos, af) + np.einsum("mij,mgj->mgi", p.Aneg, zf) + p.b[:, None, :]
            h2 = np.einsum("mij,mgj->mgi", p.Apos, zf) + np.einsum("mij,mgj->mgi", p.Aneg, af) + p.b[:, None, :]
            return np.where(ne[:, :, None], l2, inf), np.where(ne[:, :, None], h2, -inf)

        for t in range(steps):
            nlo, nhi = step(lo, hi)
            near = _close(nlo, lo, self.q_box) and _close(nhi, hi, self.q_box)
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
        return np.array(H_lo), np.array(H_hi)

    def _group_bounds(self, k, c, prev, allow, need_energy, need_final):
        """Per group (distinct c, previous mode, closing allowed) at step k: reachable
        range of the remaining final-signal contribution, and objective bounds."""
        task, p = self.task, self.p
        N = task.steps
        steps = N - k
        out = {}
        H_lo, H_hi = self._boxes(c, prev, allow, steps)
        out["rem_lo"], out["rem_hi"] = self._rem(k, H_lo, H_hi)
        if need_final:
            node = task.objective_node
            out["final"] = H_hi[steps][:, node] if p.sign < 0 else H_lo[steps][:, node]
        if need_energy:
            G = c.shape[0]
            base = np.zeros((steps, G))
            for t in range(1, steps + 1):
                base[t - 1] = np.min([_cost_lb(task, m, H_lo[t - 1], H_hi[t - 1])
                                      for m in range(p.n_modes)], axis=0)
            out["base"] = base.sum(axis=0)
            extra = np.zeros(G)
            if p.limit is None or np.any(allow):
                # completions without a new closing: charge modes only continuing a run
                nlo, nhi = self._boxes(c, prev, np.zeros(G, bool), steps) if steps else (H_lo, H_hi)
                out["nc_lo"], out["nc_hi"] = self._rem(k, nlo, nhi)
                if steps:
                    hl, hh = nlo[:steps].min(axis=0), nhi[:steps].max(axis=0)
                    charge = [m for m in range(p.n_modes) if p.is_charge[m]]
                    if charge:
                        close = np.min([_cost_lb(task, m, hl, hh) for m in charge], axis=0)
                        extra = np.maximum(0.0, close - base.max(axis=0))
            else:
                out["nc_lo"], out["nc_hi"] = out["rem_lo"], out["rem_hi"]
            out["extra"] = extra
        return out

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
        """Keep mask and priority (smaller = better) of the states at step k."""
        task, p = self.task, self.p
        S = c.shape[0]
        allow = (np.ones(S, bool) if p.limit is None else closings < p.limit)
        need_final = task.objective == "final" and not feasible_only
        need_energy = task.objective == "energy" and not feasible_only
        gkey = np.column_stack([np.round(c / p.q_c).astype(np.int64), prev.astype(np.int64),
                                allow.astype(np.int64)])
        first, inv = _group_index(gkey)
        parts = []
        for s0 in range(0, first.size, _BOUND_CHUNK):
            sel = first[s0:s0 + _BOUND_CHUNK]
            parts.append(self._group_bounds(k, c[sel], prev[sel], allow[sel], need_energy, need_final))
        gb = {key: np.concatenate([d[key] for d in parts]) for key in parts[0]}
        s_now = p.free + contrib
        rlo, rhi = gb["rem_lo"][inv], gb["rem_hi"][inv]
        ok = np.all((s_now + rhi >= p.lo - p.slack) & (s_now + rlo <= p.hi + p.slack), axis=1)
        self.stats["pruned_unreachable"] += int(S - ok.sum())
        # optimistic objective (in minimisation form) and a margin for the beam
        if need_final:
            bound = p.sign * gb["final"][inv]
        elif need_energy:
            nlo, nhi = gb["nc_lo"][inv], gb["nc_hi"][inv]
            nc_ok = np.all((s_now + nhi >= p.lo - p.slack) & (s_now + nlo <= p.hi + p.slack), axis=1)
            bound = g + gb["base"][inv] + np.where(nc_ok, 0.0, gb["extra"][inv])
        elif feasible_only:
            bound = np.zeros(S)  # beams rank by the feasibility margin alone
        else:
            bound = g.copy()
        if best is not None:
            good = bound < best - 1e-12 * max(abs(best), p.obj_scale)
            self.stats["pruned_bound"] += int((ok & ~good).sum())
            ok &= good
        width = np.maximum(p.hi - p.lo, p.tol)
        margin = np.min(np.minimum(s_now + rhi - p.lo, p.hi - s_now - rlo) / width, axis=1) \
            if len(p.nodes) else np.zeros(S)
        return ok, bound, margin

    # ---------------------------------------------------------------- search
    def _check_time(self):
        tl = self.options.time_limit
        if tl is not None and time.perf_counter() - self.t0 > tl:
            raise _Refused(f"time limit of {tl:g} s reached after {self.expanded:,} states "
                           f"expanded ({self.stats['states']:,} kept)")

    def run(self, best: Optional[float], beam: Optional[int], feasible_only: bool):
        """One pass of the DP. Returns (objective in minimisation form, mode sequence)
        of the best feasible final state, or (None, None)."""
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
        for k in range(N):
            self._check_time()
            # children: one block per mode, for every state whose previous mode allows it
            blocks = []
            for m in range(p.n_modes):
                par = np.flatnonzero(p.pred_mask[prev, m])
                if not par.size:
                    continue
                mode = task.modes[m]
                if mode.G.size:
                    okg = np.all(c[par] @ mode.G.T <= mode.h + 1e-9, axis=1)
                    self.stats["guard_blocked"] += int(par.size - okg.sum())
                    par = par[okg]
                closes = p.is_charge[m] & ~p.is_charge[prev[par]]
                ncl = closings[par] + closes
                if p.limit is not None:
                    keep = ncl <= p.limit
                    par, ncl = par[keep], ncl[keep]
                if not par.size:
                    continue
                cc = c[par] @ p.A[m].T + p.b[m]
                if task.objective == "energy":
                    step = np.zeros(par.size)
                    for i in mode.supplied:
                        C = float(task.capacitances[i])
                        if task.energy_convention == "quadratic":
                            step += C * (task.supply**2 - c[par, i] ** 2)
                        else:
                            step += C * task.supply * (task.supply - c[par, i])
                    gg = g[par] + step
                elif task.objective == "switches":
                    gg = g[par] + (prev[par] != m)
                else:
                    gg = g[par]
                ct = contrib[par] + p.Phi[:, k] * cc[:, p.nodes] if R else contrib[par]
                blocks.append((par, np.full(par.size, m, np.int64), cc, ncl, ct, gg))
            if not blocks:
                return None, None
            par, mm, c, closings, contrib, g = (np.concatenate([bl[i] for bl in blocks]) for i in range(6))
            prev = mm
            self.expanded += par.size
            if self.expanded > self.max_expanded:
                raise _Refused(f"{self.expanded:,} states expanded by step {k + 1} of {N} "
                               f"(budget {self.max_expanded:,})")
            # merge identical states, keeping the best objective so far
            keycols = [np.round(c / p.q_c).astype(np.int64), p.cls[prev][:, None]]
            if p.limit is not None:
                keycols.append(closings[:, None])
            if R:
                keycols.append(np.round(contrib / p.q_s).astype(np.int64))
            key = np.column_stack(keycols)
            sel = np.sort(_first_of_runs(key, g if merge_cost else None))
            self.stats["merged"] += int(g.size - sel.size)
            par, prev, c, closings, contrib, g = par[sel], prev[sel], c[sel], closings[sel], contrib[sel], g[sel]
            # prune: unreachable final box, objective bound
            ok, bound, margin = self._assess(k + 1, c, prev, closings, contrib, g,
                                             None if feasible_only else best, feasible_only)
            sel = np.flatnonzero(ok)
            if beam is not None and sel.size > beam:
                pr = np.lexsort((-margin[sel], bound[sel]))
                sel = np.sort(sel[pr[:beam]])
            par, prev, c, closings, contrib, g = par[sel], prev[sel], c[sel], closings[sel], contrib[sel], g[sel]
            back.append((par, prev))
            if beam is None:
                self.stats["states"] += int(sel.size)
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


def _verify(task: ModeTask, seq, prep: _Prep) -> tuple[bool, dict]:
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


def _validate(task: ModeTask):
    if task.objective not in ("energy", "final", "switches"):
        raise BackendRefused(f"unknown objective {task.objective!r} for a mode task")
    if task.objective == "final" and task.objective_node is None:
        raise BackendRefused("objective 'final' needs objective_node")
    if task.initial_mode not in task.mode_names:
        raise BackendRefused(f"initial mode {task.initial_mode!r} is not a mode of the circuit")
    for load in task.loads:
        bad = [r for r in load.final if r.lo > r.hi]
        if bad:
            return Solution(Status.INFEASIBLE, message=f"empty final box for load {load.name!r}")
    return None


def solve_modes(task: ModeTask, options: SolveOptions = SolveOptions(), *,
                max_states: int = DEFAULT_MAX_STATES, max_expanded: int = DEFAULT_MAX_EXPANDED,
                feasible_only: bool = False) -> Solution:
    """Exact optimum (or proof of infeasibility) of a mode task; see the module docstring.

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
    info = {"certified": False}
    best, seq, source = None, None, None
    try:
        # incumbents from narrow beams (any feasible sequence is a valid incumbent):
        # ranked by the objective bound, each beam pruned by the incumbent so far; when
        # those find nothing, beams ranked by the feasibility margin alone
        if not feasible_only:
            for w in BEAM_WIDTHS:
                v, s = search.run(best, beam=w, feasible_only=False)
                if v is not None and (best is None or v < best):
                    best, seq, source = v, s, f"beam {w}"
        if seq is None:
            for w in FEASIBILITY_BEAM_WIDTHS:
                v, s = search.run(None, beam=w, feasible_only=True)
                if v is not None:
                    best, seq, source = v, s, f"feasibility beam {w}"
                    break
        beam_expanded = search.expanded
        if not (feasible_only and seq is not None):
            v, s = search.run(best, beam=None, feasible_only=feasible_only)
            if v is not None and (best is None or v < best):
                best, seq, source = v, s, "exact DP"
            info["certified"] = True
    except _Refused as exc:
        raise BackendRefused(
            f"mode enumeration of {task.name!r} stopped: {exc}; {task.steps} steps over "
            f"{len(task.modes)} modes. Shorten the horizon or use `--backend highs`") from None
    info.update(search.stats, expanded=search.expanded, beam_expanded=beam_expanded,
                incumbent_from=source, tolerance=p.tol.tolist())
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

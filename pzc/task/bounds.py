"""Bounds on the circuit state of a mode automaton over the horizon (for eq 3.19).

The big-M linearisation of a product w_m(k)·c_i(k-1) (thesis eq 3.19) needs
m <= c_i(k-1) <= M. The thesis takes M = Vmax and m = Vmin; here both come from
reachability over the mode graph and the horizon, which is never looser and is
tighter at early steps, for nodes the graph only fills slowly (the storage voltage is 0
until a recovery mode has run) and, under a charge limit, for everything charged once.

The abstract state of step k is a set of (mode m, closings used j) pairs (BFS layers
over the graph; j counts closings of the supply switch, SwitchedTask.closes_supply, and
pairs with j > charge_limit are dropped), each with a polytope

    P = { c : lo <= c <= hi,  q_lo <= C·c <= q_hi }     (box and stored charge C·c)

computed forward:

    pre[k, m, j]   contains c(k-1) whenever m is active at k after j closings: the union
                   (componentwise hull of the bounds) over predecessors (a, j') with an
                   edge a -> m and j = j' + [a -> m closes the supply], clipped by m's
                   guard G_m c <= h_m (interval constraint propagation); at k = 0 it is
                   the point c0 when initial -> m is an edge and c0 satisfies the guard;
    post[k, m, j]  the bounds of A_m c + b_m over pre[k, m, j]: each node's range and the
                   charge's range are exact linear maxima over the polytope (taken over
                   its vertices: box corners and box edges cut by the two charge planes).

The charge row is what keeps the bounds tight under a charge limit: a recovery exchange
conserves charge (it moves it between nodes), drains lose it, only charge modes add it;
a box alone forgets that both nodes cannot be full at once and drifts to [0, Vs].

Mode m is *reachable* at k when some pre[k, m, j] is not empty. The per-mode boxes
pre[k, m] / post[k, m] are unions over j; the box of c(k) is the union of post[k, m]
over reachable m; pre[k, m] bounds the product w_m(k)·c(k-1) when w_m(k) = 1. All bounds
are sound: every legal mode sequence within the charge limit keeps c(k) inside them (up
to floating-point rounding, ~1e-14 V, far below solver tolerances).

``task.node_bounds`` (lo, hi), when given, overrides the derived boxes for every step and
mode (studies of a badly chosen M); reachability then comes from the graph, c0, the
charge limit and the guards clipping that box.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pzc.task.switched import SwitchedTask


@dataclass(frozen=True)
class ModeBounds:
    """Per-step, per-mode boxes of the circuit state (see the module docstring).

    lo, hi        (N, n)     box of c(k), k = 0..N-1
    pre_lo/pre_hi (N, M, n)  box of c(k-1) when mode m is active at k (NaN: unreachable)
    post_lo/..hi  (N, M, n)  box of c(k) when mode m is active at k (NaN: unreachable)
    reachable     N frozensets of mode indices possible at step k
    naive_lo/hi   (n,)       the thesis's [Vmin, Vmax] per node (eq 3.19 with M = Vmax)
    q_lo, q_hi    (N,)       range of the stored charge C·c(k) (C = node capacitances)
    pre_q_lo/hi   (N, M)     range of C·c(k-1) when mode m is active at k (NaN: unreachable)
    source        "derived" or "task.node_bounds"
    override_cuts nodes whose task.node_bounds exclude states the derived bounds reach
                  (that override may cut off legal trajectories, hence optima)
    """

    node_names: tuple[str, ...]
    mode_names: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray
    pre_lo: np.ndarray
    pre_hi: np.ndarray
    post_lo: np.ndarray
    post_hi: np.ndarray
    reachable: tuple[frozenset, ...]
    naive_lo: np.ndarray
    naive_hi: np.ndarray
    q_lo: np.ndarray
    q_hi: np.ndarray
    pre_q_lo: np.ndarray
    pre_q_hi: np.ndarray
    source: str = "derived"
    override_cuts: tuple[str, ...] = ()

    @property
    def steps(self) -> int:
        return int(self.lo.shape[0])

    def contains(self, k: int, c: np.ndarray, tol: float = 1e-9) -> bool:
        """Is the circuit state c at step k inside the step's box?"""
        return bool(np.all(c >= self.lo[k] - tol) and np.all(c <= self.hi[k] + tol))

    def summary(self) -> dict:
        """What the big-M rows used, per node: the widest interval over the horizon,
        the thesis's [Vmin, Vmax], the fraction of that width saved at the widest step
        and on average over the steps, the first step whose box is the widest, and the
        average fraction saved on the products' M - m (boxes of c(k-1) per active mode,
        k >= 1)."""
        out = {"source": self.source, "steps": self.steps,
               "override_cuts": list(self.override_cuts),
               "reachable_modes": [sorted(self.mode_names[m] for m in r) for r in self.reachable],
               "nodes": {}}
        naive_w = self.naive_hi - self.naive_lo
        width = self.hi - self.lo
        pre_w = (self.pre_hi - self.pre_lo)[1:]
        for i, name in enumerate(self.node_names):
            nw = float(naive_w[i]) if naive_w[i] > 0 else 1.0
            out["nodes"][name] = {
                "widest": (float(self.lo[:, i].min()), float(self.hi[:, i].max())),
                "naive": (float(self.naive_lo[i]), float(self.naive_hi[i])),
                "saved_at_widest": 1.0 - float(self.hi[:, i].max() - self.lo[:, i].min()) / nw,
                "saved_mean": 1.0 - float(width[:, i].mean()) / nw,
                "first_widest_step": int(np.argmax(width[:, i] >= width[:, i].max() - 1e-12)),
                "product_saved_mean": 1.0 - float(np.nanmean(pre_w[:, :, i])) / nw
                if np.isfinite(pre_w[:, :, i]).any() else 0.0,
            }
        return out

    def describe(self) -> str:
        """A few lines for the report ("bounds used")."""
        s = self.summary()
        lines = [f"bounds used ({s['source']}, {s['steps']} steps):"]
        if self.override_cuts:
            lines.append("  warning: node_bounds exclude reachable states of "
                         + ", ".join(self.override_cuts) + " (may cut off the optimum)")
        for name, d in s["nodes"].items():
            lo, hi = d["widest"]
            nlo, nhi = d["naive"]
            lines.append(
                f"  {name}: widest [{lo:.4g}, {hi:.4g}] V (from step {d['first_widest_step']})"
                f" vs [{nlo:.4g}, {nhi:.4g}] V naive; {100 * d['saved_mean']:.0f} % narrower"
                f" on average, {100 * d['saved_at_widest']:.0f} % at the widest; product"
                f" M - m {100 * d['product_saved_mean']:.0f} % narrower on average")
        return "\n".join(lines)


def affine_box(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Exact box image of [lo, hi] under c -> A c + b (interval arithmetic)."""
    Ap, An = np.maximum(A, 0.0), np.minimum(A, 0.0)
    return Ap @ lo + An @ hi + b, Ap @ hi + An @ lo + b


def clip_box(G: np.ndarray, h: np.ndarray, lo: np.ndarray, hi: np.ndarray, rounds: int = 2):
    """Tighten [lo, hi] with the rows G c <= h (interval constraint propagation);
    returns None when the rows cannot hold anywhere in the box."""
    lo, hi = lo.astype(float).copy(), hi.astype(float).copy()
    for _ in range(rounds):
        for g, hg in zip(G, h):
            gmin = np.where(g > 0, g * lo, g * hi)  # smallest value of each term
            total = float(gmin.sum())
            if total > hg + 1e-12 * max(1.0, abs(hg)):
                return None
            for i in np.flatnonzero(g):
                rest = total - gmin[i]
                bound = (hg - rest) / g[i]
                if g[i] > 0:
                    hi[i] = min(hi[i], bound)
                else:
                    lo[i] = max(lo[i], bound)
            if np.any(lo > hi + 1e-12):
                return None
            hi = np.maximum(hi, lo)
    return lo, hi


def naive_range(task: SwitchedTask) -> tuple[np.ndarray, np.ndarray]:
    """The thesis's [Vmin, Vmax] (eq 3.19: M = Vmax, m = Vmin): 0 and the supply,
    widened to the initial state and to every mode's constant term."""
    consts = np.concatenate([[0.0, task.supply], task.c0] + [m.b for m in task.modes])
    vmin, vmax = float(min(0.0, consts.min())), float(max(abs(task.supply), consts.max()))
    n = task.n_nodes
    return np.full(n, vmin), np.full(n, vmax)


def tighten(lo, hi, qlo, qhi, C):
    """Make the box and the charge range of a polytope consistent; None when empty."""
    qlo, qhi = max(qlo, float(C @ lo)), min(qhi, float(C @ hi))
    if qlo > qhi + 1e-12 * max(1.0, abs(qlo), abs(qhi)) or (lo > hi + 1e-12).any():
        return None
    qhi = max(qhi, qlo)
    pos = C > 0
    # c_i <= (q_hi - sum_{j != i} C_j lo_j) / C_i, and the mirror bound
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(pos, (qhi - (C @ lo - C * lo)) / C, np.inf)
        down = np.where(pos, (qlo - (C @ hi - C * hi)) / C, -np.inf)
    lo2 = np.maximum(lo, down)
    hi2 = np.maximum(np.minimum(hi, up), lo2)
    return lo2, hi2, qlo, qhi


def _corner_bits(n: int) -> np.ndarray:
    return ((np.arange(2 ** n)[:, None] >> np.arange(n)) & 1).astype(float)


def polytope_vertices(lo, hi, C, qlo, qhi, max_nodes: int = 12) -> np.ndarray:
    """Candidate vertices of {lo <= c <= hi, qlo <= C·c <= qhi} (rows): the box corners
    inside the slab and the points where box edges cross the two charge planes. Every
    vertex of the polytope is among them, so a linear maximum over them is exact. With
    more than ``max_nodes`` nodes only the box corners' interval is used (still sound)."""
    n = lo.size
    if n > max_nodes:
        return np.vstack([lo, hi])
    corners = lo + _corner_bits(n) * (hi - lo)
    nz = np.flatnonzero(C != 0)
    q_corner = corners @ C
    # for edge i through each corner: c_i = (q - (C·corner - C_i corner_i)) / C_i
    rest = q_corner[:, None] - corners[:, nz] * C[nz]  # (2^n, |nz|)
    pts = []
    for q in (qlo, qhi):
        ci = (q - rest) / C[nz]
        ok = (ci >= lo[nz] - 1e-12) & (ci <= hi[nz] + 1e-12)
        r, j = np.nonzero(ok)
        p = corners[r].copy()
        p[np.arange(r.size), nz[j]] = np.clip(ci[r, j], lo[nz[j]], hi[nz[j]])
        pts.append(p)
    V = np.vstack([corners] + pts)
    qv = V @ C
    eps = 1e-9 * max(1e-30, abs(qlo), abs(qhi))
    keep = (qv >= qlo - eps) & (qv <= qhi + eps)
    return V[keep] if keep.any() else corners


def _post(mode, lo, hi, qlo, qhi, C):
    """Bounds of A c + b (each node and the charge C·c) over the polytope."""
    V = polytope_vertices(lo, hi, C, qlo, qhi)
    G = np.vstack([mode.A, C @ mode.A])
    g0 = np.append(mode.b, C @ mode.b)
    vals = V @ G.T + g0
    vmin, vmax = vals.min(axis=0), vals.max(axis=0)
    alo, ahi = affine_box(mode.A, mode.b, lo, hi)  # never looser than plain intervals
    plo, phi = np.maximum(vmin[:-1], alo), np.minimum(vmax[:-1], ahi)
    return tighten(plo, np.maximum(phi, plo), float(vmin[-1]), float(vmax[-1]), C)


def mode_bounds(task: SwitchedTask) -> ModeBounds:
    """Reachable modes per step and bounds of the circuit state (module docstring)."""
    N, M, n = task.steps, len(task.modes), task.n_nodes
    succ = task.successors()
    init = task.mode_index(task.initial_mode)
    C = np.asarray(task.capacitances, float).reshape(n)
    if not np.all(np.isfinite(C)) or np.any(C < 0):
        C = np.zeros(n)  # no charge row; boxes only
    K = task.charge_limit
    override = task.node_bounds is not None
    if override:
        olo = np.asarray(task.node_bounds[0], float).reshape(n)
        ohi = np.asarray(task.node_bounds[1], float).reshape(n)
        obox = (olo, ohi, float(C @ olo), float(C @ ohi))
    c0 = task.c0.astype(float)
    q0 = float(C @ c0)
    # post states of the previous step: (mode, closings) -> (lo, hi, qlo, qhi)
    prev_states = {(init, 0): (c0, c0, q0, q0)}
    shape = (N, M)
    pre_lo, pre_hi = np.full(shape + (n,), np.nan), np.full(shape + (n,), np.nan)
    post_lo, post_hi = np.full(shape + (n,), np.nan), np.full(shape + (n,), np.nan)
    pq_lo, pq_hi = np.full(shape, np.nan), np.full(shape, np.nan)
    reachable, q_lo, q_hi, memo = [], [], [], {}
    for k in range(N):
        gathered: dict = {}
        for (a, j), box in prev_states.items():
            for m in succ[a]:
                jj = j + int(task.closes_supply(a, m)) if K is not None else 0
                if K is not None and jj > K:
                    continue
                if k > 0 and override:
                    box = obox
                gathered.setdefault((m, jj), []).append(box)
        states = {}
        for (m, jj), boxes in gathered.items():
            mode = task.modes[m]
            lo = np.min([b[0] for b in boxes], axis=0)
            hi = np.max([b[1] for b in boxes], axis=0)
            qlo, qhi = min(b[2] for b in boxes), max(b[3] for b in boxes)
            if k == 0:
                if not mode.allows(c0):
                    continue
            elif mode.G.size:
                clipped = clip_box(mode.G, mode.h, lo, hi)
                if clipped is None:
                    continue
                lo, hi = clipped
            pre = tighten(lo, hi, qlo, qhi, C)
            if pre is None:
                continue
            if override:
                post = obox
            else:
                key = (m, pre[0].tobytes(), pre[1].tobytes(), pre[2], pre[3])
                if key not in memo:  # boxes settle after a few steps: reuse the images
                    memo[key] = _post(mode, *pre, C)
                post = memo[key]
            if post is None:
                continue
            states[(m, jj)] = post
            for arr, val, f in ((pre_lo, pre[0], np.fmin), (pre_hi, pre[1], np.fmax),
                                (post_lo, post[0], np.fmin), (post_hi, post[1], np.fmax)):
                arr[k, m] = f(arr[k, m], val)
            pq_lo[k, m] = np.fmin(pq_lo[k, m], pre[2])
            pq_hi[k, m] = np.fmax(pq_hi[k, m], pre[3])
        if not states:
            raise ValueError(f"no mode of {task.name!r} can be active at step {k}: the mode "
                             "graph, the guards or the charge limit stop every sequence")
        reachable.append(frozenset(m for m, _ in states))
        q_lo.append(min(b[2] for b in states.values()))
        q_hi.append(max(b[3] for b in states.values()))
        prev_states = states
    idx = [sorted(r) for r in reachable]
    lo = np.array([np.min(post_lo[k, idx[k]], axis=0) for k in range(N)])
    hi = np.array([np.max(post_hi[k, idx[k]], axis=0) for k in range(N)])
    nlo, nhi = naive_range(task)
    cuts: tuple[str, ...] = ()
    if override:
        d = mode_bounds(replace(task, node_bounds=None))
        tol = 1e-9 * max(1.0, float(np.abs(d.hi).max()))
        cuts = tuple(name for i, name in enumerate(task.node_names)
                     if d.lo[:, i].min() < olo[i] - tol or d.hi[:, i].max() > ohi[i] + tol)
    return ModeBounds(task.node_names, task.mode_names, lo, hi, pre_lo, pre_hi, post_lo,
                      post_hi, tuple(reachable), nlo, nhi, np.array(q_lo), np.array(q_hi),
                      pq_lo, pq_hi, "task.node_bounds" if override else "derived", cuts)

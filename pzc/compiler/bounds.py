"""Interval bounds on the circuit state of a mode automaton over the horizon (for eq 3.19).

The big-M linearisation of a product w_m(k)·c_i(k-1) (thesis eq 3.19) needs
m <= c_i(k-1) <= M. The thesis takes M = Vmax and m = Vmin; here both come from
reachability over the networkx mode graph and interval arithmetic over the horizon,
which is never looser and is much tighter at early steps and for nodes the graph only
fills slowly (the storage voltage is 0 until a recovery mode has run).

For every step k = 0..N-1 and mode m this computes

    pre[k, m]   a box containing c(k-1) whenever mode m is active at step k: the union,
                over the modes a that may precede m (edge a -> m, a active at k-1), of
                post[k-1, a] clipped by m's guard G_m c <= h_m (one round of interval
                constraint propagation per guard row); at k = 0 it is the point c0
                when initial -> m is an edge and c0 satisfies the guard;
    post[k, m]  A_m pre[k, m] + b_m in interval arithmetic (positive/negative split of
                A_m), a box containing c(k) whenever m is active at k.

Mode m is *reachable* at k when pre[k, m] is not empty (BFS layers over the graph,
pruned by the guards). The box of c(k) is the union of post[k, m] over reachable m;
pre[k, m] bounds the product w_m(k)·c(k-1) when w_m(k) = 1. All boxes are sound: every
legal mode sequence keeps c(k) inside them (up to floating-point rounding, ~1e-15 V,
far below solver tolerances).

``task.node_bounds`` (lo, hi), when given, overrides the derived boxes for every step and
mode (studies of a badly chosen M); reachability then comes from the graph, c0 and the
guards clipping that box.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pzc.compiler.modes import ModeTask


@dataclass(frozen=True)
class ModeBounds:
    """Per-step, per-mode boxes of the circuit state (see the module docstring).

    lo, hi        (N, n)     box of c(k), k = 0..N-1
    pre_lo/pre_hi (N, M, n)  box of c(k-1) when mode m is active at k (NaN: unreachable)
    post_lo/..hi  (N, M, n)  box of c(k) when mode m is active at k (NaN: unreachable)
    reachable     N frozensets of mode indices possible at step k
    naive_lo/hi   (n,)       the thesis's [Vmin, Vmax] per node (eq 3.19 with M = Vmax)
    source        "derived" or "task.node_bounds"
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
    source: str = "derived"

    @property
    def steps(self) -> int:
        return int(self.lo.shape[0])

    def contains(self, k: int, c: np.ndarray, tol: float = 1e-9) -> bool:
        """Is the circuit state c at step k inside the step's box?"""
        return bool(np.all(c >= self.lo[k] - tol) and np.all(c <= self.hi[k] + tol))

    def previous_box(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Box of c(k-1); for k = 0 the initial state c0 (stored as pre of any mode)."""
        if k > 0:
            return self.lo[k - 1], self.hi[k - 1]
        return np.nanmin(self.pre_lo[0], axis=0), np.nanmax(self.pre_hi[0], axis=0)

    def summary(self) -> dict:
        """What the big-M rows used, per node: the widest interval over the horizon,
        the thesis's [Vmin, Vmax], the fraction of that width saved at the widest step
        and on average over the steps, and the first step whose box is the widest."""
        out = {"source": self.source, "steps": self.steps,
               "reachable_modes": [sorted(self.mode_names[m] for m in r) for r in self.reachable],
               "nodes": {}}
        naive_w = self.naive_hi - self.naive_lo
        width = self.hi - self.lo
        for i, name in enumerate(self.node_names):
            nw = float(naive_w[i]) if naive_w[i] > 0 else 1.0
            out["nodes"][name] = {
                "widest": (float(self.lo[:, i].min()), float(self.hi[:, i].max())),
                "naive": (float(self.naive_lo[i]), float(self.naive_hi[i])),
                "saved_at_widest": 1.0 - float(self.hi[:, i].max() - self.lo[:, i].min()) / nw,
                "saved_mean": 1.0 - float(width[:, i].mean()) / nw,
                "first_widest_step": int(np.argmax(width[:, i] >= width[:, i].max() - 1e-12)),
            }
        return out

    def describe(self) -> str:
        """A few lines for the report ("bounds used")."""
        s = self.summary()
        lines = [f"bounds used ({s['source']}, {s['steps']} steps):"]
        for name, d in s["nodes"].items():
            lo, hi = d["widest"]
            nlo, nhi = d["naive"]
            lines.append(
                f"  {name}: widest [{lo:.4g}, {hi:.4g}] V (from step {d['first_widest_step']})"
                f" vs [{nlo:.4g}, {nhi:.4g}] V naive; {100 * d['saved_mean']:.0f} % narrower"
                f" on average, {100 * d['saved_at_widest']:.0f} % at the widest")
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


def naive_range(task: ModeTask) -> tuple[np.ndarray, np.ndarray]:
    """The thesis's [Vmin, Vmax] (eq 3.19: M = Vmax, m = Vmin): 0 and the supply,
    widened to the initial state and to every mode's constant term."""
    consts = np.concatenate([[0.0, task.supply], task.c0] + [m.b for m in task.modes])
    vmin, vmax = float(min(0.0, consts.min())), float(max(abs(task.supply), consts.max()))
    n = task.n_nodes
    return np.full(n, vmin), np.full(n, vmax)


def mode_bounds(task: ModeTask) -> ModeBounds:
    """Reachable modes per step and interval boxes of the circuit state (module doc)."""
    N, M, n = task.steps, len(task.modes), task.n_nodes
    succ = task.successors()
    pred = [[a for a in range(M) if m in succ[a]] for m in range(M)]
    init = task.mode_index(task.initial_mode)
    nan = np.full((N, M, n), np.nan)
    pre_lo, pre_hi, post_lo, post_hi = nan.copy(), nan.copy(), nan.copy(), nan.copy()
    override = task.node_bounds is not None
    if override:
        olo = np.asarray(task.node_bounds[0], float).reshape(n)
        ohi = np.asarray(task.node_bounds[1], float).reshape(n)
    c0 = task.c0.astype(float)
    active_prev = {init}
    reachable = []
    for k in range(N):
        active = set()
        for m, mode in enumerate(task.modes):
            boxes = []
            for a in pred[m]:
                if a not in active_prev:
                    continue
                if k == 0:
                    box = (c0, c0) if mode.allows(c0) else None
                elif override:
                    box = (olo, ohi)
                else:
                    box = (post_lo[k - 1, a], post_hi[k - 1, a])
                if box is not None and mode.G.size and k > 0:
                    box = clip_box(mode.G, mode.h, *box)
                if box is not None:
                    boxes.append(box)
            if not boxes:
                continue
            plo = np.min([b[0] for b in boxes], axis=0)
            phi = np.max([b[1] for b in boxes], axis=0)
            pre_lo[k, m], pre_hi[k, m] = plo, phi
            if override:
                post_lo[k, m], post_hi[k, m] = olo, ohi
            else:
                post_lo[k, m], post_hi[k, m] = affine_box(mode.A, mode.b, plo, phi)
            active.add(m)
        if not active:
            raise ValueError(f"no mode of {task.name!r} can be active at step {k}: "
                             "the mode graph or the guards stop every sequence")
        reachable.append(frozenset(active))
        active_prev = active
    idx = [sorted(r) for r in reachable]
    lo = np.array([np.min(post_lo[k, idx[k]], axis=0) for k in range(N)])
    hi = np.array([np.max(post_hi[k, idx[k]], axis=0) for k in range(N)])
    nlo, nhi = naive_range(task)
    return ModeBounds(task.node_names, task.mode_names, lo, hi, pre_lo, pre_hi, post_lo,
                      post_hi, tuple(reachable), nlo, nhi,
                      "task.node_bounds" if override else "derived")

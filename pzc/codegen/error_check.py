"""The exactness check of a least-error law (:mod:`pzc.codegen.law_error`).

The check of :mod:`pzc.codegen.exactness` (same points, counts and certificate part),
with its reference replaced: at decision step k after level p the optimum is found by
brute force over *every* legal sequence of the remaining N - k steps (no pruning, no
merging; :func:`all_sequences`), the least weighted squared final error among those
meeting the final box (eq 2.9 with weights), and a few points are solved from scratch by
the ``enumerate`` back end (the exact split-and-join of pzc.solvers.dp_finite). The C
law's plan is re-simulated in double precision in physical units (its final box, its
legality, its error) by :class:`pzc.codegen.exactness.Tally`; ``worst_energy_gap`` is
then the relative gap in the error.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pzc.codegen.exactness import CROSS_CHECKS, MIN_POINTS, CLaw, Exactness, Tally
from pzc.codegen.family import at_state
from pzc.codegen.law import too_many_candidates
from pzc.codegen.law_error import ErrorLaw, final_rows, legality
from pzc.task.switched import SwitchedTask

#: legal sequences the brute force enumerates per (step, level) at most
MAX_SEQUENCES = 2 ** 22


def all_sequences(task: SwitchedTask, k: int, prev: int) -> np.ndarray:
    """(S, N - k) every legal level sequence of steps k..N-1 after level ``prev`` (mode
    graph and guards)."""
    L = np.isfinite(legality(task))
    seqs = np.flatnonzero(L[prev])[:, None].astype(np.int16)
    for _ in range(task.steps - k - 1):
        parts = [np.column_stack([seqs[seqs[:, -1] == a], np.full(int((seqs[:, -1] == a).sum()), b, np.int16)])
                 for a in range(L.shape[0]) for b in np.flatnonzero(L[a])]
        seqs = np.concatenate(parts)
        if len(seqs) > MAX_SEQUENCES:
            raise too_many_candidates(task, len(seqs), k, MAX_SEQUENCES, "be checked by brute force")
    return seqs


class BruteForce:
    """The least error over every legal sequence meeting the final box, per (k, p): an
    exact nearest-point search (scipy's cKDTree in the coordinates sqrt(w) (z + d)) over
    all of them, the nearest few tried for the final box and every sequence when none of
    those meets it."""

    NEAREST = 32

    def __init__(self, task: SwitchedTask, law: ErrorLaw):
        rows, Phi, maps, t, w, lo_w, hi_w, boxed = final_rows(task, law.box)
        self.t, self.w, self.lo_w, self.hi_w, self.maps = t, w, lo_w, hi_w, maps
        self.V, self.Phi, self.task = law.voltages, Phi, task

    def optima(self, k: int, p: int, xs: np.ndarray) -> np.ndarray:
        """(P,) the least error from each state of ``xs`` (inf without a feasible sequence)."""
        from scipy.spatial import cKDTree

        seqs = all_sequences(self.task, k, p)
        d = self.V[seqs] @ self.Phi[:, k:].T - self.t
        sw = np.sqrt(self.w)
        z = xs @ self.maps[k].T
        tree = cKDTree(-d * sw)
        near = min(self.NEAREST, len(d))
        _, idx = tree.query(z * sw, k=near)
        idx = idx.reshape(len(z), near)
        out = np.full(len(z), np.inf)
        for n in range(len(z)):
            err = self._errors(z[n], d[idx[n]])
            if not np.isfinite(err).any():
                err = self._errors(z[n], d)
            out[n] = err.min()
        return out

    def _errors(self, z: np.ndarray, d: np.ndarray) -> np.ndarray:
        s = z + d + self.t
        ok = np.all((s >= self.lo_w) & (s <= self.hi_w), axis=1)
        return np.where(ok, ((z + d) ** 2) @ self.w, np.inf)


def check(task: SwitchedTask, law: ErrorLaw, lib: Path, fmt: str, points: int = MIN_POINTS,
          seed: int = 1, progress=None, cross_checks: int = CROSS_CHECKS) -> Exactness:
    """The comparison of the module docstring over the law's verification points."""
    rng = np.random.default_rng(seed)
    claw = CLaw(lib, law, fmt)
    pts, corners = law.verification_points(points, rng)
    brute = BruteForce(task, law)
    prev = np.array([law.prev_mode(x) for _, x in pts])
    steps = np.array([k for k, _ in pts])
    optimum = np.full(len(pts), np.inf)
    for k, p in sorted({(int(k), int(p)) for k, p in zip(steps, prev)}):
        at = np.flatnonzero((steps == k) & (prev == p))
        optimum[at] = brute.optima(k, p, np.array([pts[i][1] for i in at]))
    tally = Tally(task)
    for n, (k, x) in enumerate(pts):
        a, plan = claw.decide(k, x)
        tally.add(a, plan, float(optimum[n]), x, (k, int(prev[n])),
                  lambda: at_state(task, law.box, x, k, int(prev[n])))
        if progress and n % 500 == 0:
            progress(n, len(pts))
    agreed, checked = _cross_check(task, law, pts, optimum, rng, cross_checks)
    if progress:  # the bar to its end, as exactness.check's
        progress(len(pts), len(pts))
    return tally.result(pts, np.arange(len(pts)) < corners, checked, agreed)


def _cross_check(task, law, pts, optimum, rng, count) -> tuple[int, int]:
    """Solve ``count`` points from scratch with the enumerate back end and compare its
    least error (or its proof of infeasibility) with the brute force's."""
    from pzc.ir import Status
    from pzc.solvers.base import SolveOptions
    from pzc.solvers.enumerate import EnumerateBackend

    backend = EnumerateBackend()
    picks = rng.choice(len(pts), min(count, len(pts)), replace=False)
    agreed = 0
    for i in picks:
        k, x = pts[int(i)]
        sol = backend.solve(None, at_state(task, law.box, x, k, law.prev_mode(x)), SolveOptions())
        opt = optimum[int(i)]
        if not math.isfinite(opt):
            agreed += int(sol.status is Status.INFEASIBLE)
        else:
            agreed += int(sol.status is Status.OPTIMAL and abs(sol.objective - opt) <= 1e-9 * max(1e-300, abs(opt)))
    return agreed, len(picks)


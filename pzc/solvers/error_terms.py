"""``minimize error`` on a DiscreteTask as arrays, shared by the exact solvers.

The final signals are affine in the step voltages (eq 2.7): s = free + Phi V[seq] for
the signals of the task's final lines (in their order). The objective is
sum_i w_i (s_i - target_i)² over the weighted lines (eq 2.9 with weights, eq 4.17);
lines with a finite tolerance are also hard boxes, accepted with the tolerance rule of
the enumerate back end (:func:`pzc.solvers.enumerate.final_tolerance`). Used by the
``enumerate`` join and by the branch and bound's incumbent evaluation, so both judge a
sequence by the same numbers.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pzc.task.plant import DiscreteTask


class ErrorTerms:
    def __init__(self, task: "DiscreteTask"):
        from pzc.solvers.enumerate import final_tolerance

        self.task = task
        self.L, self.N = len(task.levels), int(task.steps)
        self.init = task.levels.index(task.initial_level)
        self.V = task.voltages
        self.legal_cost = np.full((self.L, self.L), np.inf)  # 0 on an edge, inf elsewhere
        self.CH = np.zeros((self.L, self.L), dtype=np.int64)
        for a, b, d in task.edges():
            self.legal_cost[a, b] = 0.0
            self.CH[a, b] = int(d.get("charges", 0))
        rows = task.final
        sig = np.array([r.signal for r in rows], dtype=int)
        self.m = len(rows)
        free = np.asarray(task.free_response(), float)
        Phi = np.asarray(task.input_map(), float) if self.N else np.zeros((free.shape[0], 0))
        self.free, self.Phi = free[sig], Phi[sig]
        self.t = np.array([r.target for r in rows], dtype=float)
        self.w = np.array([0.0 if r.weight is None else r.weight for r in rows], dtype=float)
        self.box = np.array([r.is_box for r in rows], dtype=bool)
        self.lo = np.array([r.lo for r in rows], dtype=float)[self.box]
        self.hi = np.array([r.hi for r in rows], dtype=float)[self.box]
        vmax = float(np.max(np.abs(self.V))) if self.L else 0.0
        scale = np.abs(self.free) + np.abs(self.Phi).sum(axis=1) * vmax
        self.tol = final_tolerance(self.lo, self.hi, scale[self.box])

    # ------------------------------------------------------------- final signals
    def signals(self, seqs: np.ndarray) -> np.ndarray:
        """Final signals (P, m) of level sequences (P, N)."""
        seqs = np.atleast_2d(np.asarray(seqs, int))
        return self.free[None, :] + self.V[seqs] @ self.Phi.T

    def inside(self, S: np.ndarray) -> np.ndarray:
        """Every hard box holds (within the tolerance rule), per signal vector (..., m)."""
        Sb = S[..., self.box]
        return np.all((Sb >= self.lo - self.tol) & (Sb <= self.hi + self.tol), axis=-1)

    def error(self, S: np.ndarray) -> np.ndarray:
        """sum_i w_i (s_i - target_i)² per signal vector (..., m)."""
        return np.sum(self.w * (S - self.t) ** 2, axis=-1)

    # ---------------------------------------------------------------- sequences
    def _prev(self, seqs: np.ndarray) -> np.ndarray:
        return np.concatenate([np.full((seqs.shape[0], 1), self.init), seqs[:, :-1]], axis=1)

    def charges(self, seq: np.ndarray) -> int:
        seqs = np.atleast_2d(np.asarray(seq, int))
        return int(self.CH[self._prev(seqs), seqs].sum())

    def feasible(self, seqs: np.ndarray) -> np.ndarray:
        """Legal on the automaton, within the charge limit, inside the boxes."""
        seqs = np.atleast_2d(np.asarray(seqs, int))
        if seqs.shape[1] == 0:
            return self.inside(self.free[None, :])
        prev = self._prev(seqs)
        ok = np.all(np.isfinite(self.legal_cost[prev, seqs]), axis=1)
        if self.task.charge_limit is not None:
            ok &= self.CH[prev, seqs].sum(axis=1) <= self.task.charge_limit
        return ok & self.inside(self.signals(seqs))

    def sequence_error(self, seq: np.ndarray) -> float:
        return float(self.error(self.signals(np.asarray(seq, int)[None, :]))[0])

"""``minimize error`` on a finite-state switched task as arrays, shared by the exact solvers.

On a finite-state task (every A_m = 0, :attr:`SwitchedTask.is_finite_state`) the node
voltages of step k are the values of the mode chosen at k, so the final signals are
affine in the mode sequence (eq 2.7): s_r = free_r + sum_k Phi[r, k] value[seq_k, node_r]
for the final lines of every load, in load then line order. The objective is
sum_r w_r (s_r - target_r)² over the actuators' weighted lines (eq 2.9 with weights,
eq 4.17); lines with a finite tolerance (the robust scenario loads' included) are also
hard boxes, accepted with the rule of :func:`pzc.solvers.exact.final_tolerance`. Used by
the meet-in-the-middle join (:mod:`pzc.solvers.dp_finite`), the osqp branch and bound's
incumbents and the outer approximation's upper bounds, so all judge a sequence by the
same numbers.
"""
from __future__ import annotations

import numpy as np

from pzc.solvers.exact import FinalRows, final_tolerance
from pzc.task.switched import SwitchedTask


class FinalError:
    def __init__(self, task: SwitchedTask):
        self.task = task
        self.L, self.N = len(task.modes), int(task.steps)
        self.init = task.mode_index(task.initial_mode)
        mode_values = task.mode_values()  # (M, n_c)
        # legal_cost[a, b]: 0 when b may follow a (edge and guard at a's value), inf
        # elsewhere; legal_first[b]: the same for step 0, from the initial mode at c0
        self.legal_cost = np.full((self.L, self.L), np.inf)
        self.legal_first = np.full(self.L, np.inf)
        self.CH = np.zeros((self.L, self.L), dtype=np.int64)
        for a, b, d in task.edges():
            if task.modes[b].allows(mode_values[a]):
                self.legal_cost[a, b] = 0.0
            if a == self.init and task.modes[b].allows(task.c0):
                self.legal_first[b] = 0.0
            self.CH[a, b] = int(d["charges"])
        rows = FinalRows.of(task)
        self.m, self.nodes = len(rows), rows.nodes
        self.values = mode_values[:, rows.nodes]  # (M, R): the voltage each mode puts on each row's node
        self.free, self.Phi = rows.free, rows.Phi
        self.t, self.w = rows.target, rows.weight
        self.box = rows.is_box
        self.lo, self.hi = rows.lo[self.box], rows.hi[self.box]
        vmax = np.abs(self.values).max(axis=0) if self.L else np.zeros(self.m)
        scale = np.abs(self.free) + np.abs(self.Phi).sum(axis=1) * vmax
        self.tol = final_tolerance(self.lo, self.hi, scale[self.box])

    # ------------------------------------------------------------- final signals
    def signals(self, seqs: np.ndarray) -> np.ndarray:
        """Final signals (P, m) of mode sequences (P, N)."""
        seqs = np.atleast_2d(np.asarray(seqs, int))
        inputs = np.empty((seqs.shape[0], self.m))
        for node in np.unique(self.nodes):  # the rows one node feeds share its voltages
            on = self.nodes == node
            inputs[:, on] = self.values[:, np.flatnonzero(on)[0]][seqs] @ self.Phi[on].T
        return self.free[None, :] + inputs

    def inside(self, S: np.ndarray) -> np.ndarray:
        """Every hard box holds (within the tolerance rule), per signal vector (..., m)."""
        Sb = S[..., self.box]
        return np.all((Sb >= self.lo - self.tol) & (Sb <= self.hi + self.tol), axis=-1)

    def error(self, S: np.ndarray) -> np.ndarray:
        """sum_r w_r (s_r - target_r)² per signal vector (..., m)."""
        return np.sum(self.w * (S - self.t) ** 2, axis=-1)

    # ---------------------------------------------------------------- sequences
    def _prev(self, seqs: np.ndarray) -> np.ndarray:
        return np.concatenate([np.full((seqs.shape[0], 1), self.init), seqs[:, :-1]], axis=1)

    def charges(self, seq: np.ndarray) -> int:
        seqs = np.atleast_2d(np.asarray(seq, int))
        return int(self.CH[self._prev(seqs), seqs].sum())

    def feasible(self, seqs: np.ndarray) -> np.ndarray:
        """Legal on the mode graph and the guards, within the charge limit, inside the boxes."""
        seqs = np.atleast_2d(np.asarray(seqs, int))
        if seqs.shape[1] == 0:
            return self.inside(self.free[None, :])
        prev = self._prev(seqs)
        ok = np.isfinite(self.legal_first[seqs[:, 0]])
        ok &= np.all(np.isfinite(self.legal_cost[prev[:, 1:], seqs[:, 1:]]), axis=1)
        if self.task.charge_limit is not None:
            ok &= self.CH[prev, seqs].sum(axis=1) <= self.task.charge_limit
        return ok & self.inside(self.signals(seqs))

    def sequence_error(self, seq: np.ndarray) -> float:
        return float(self.error(self.signals(np.asarray(seq, int)[None, :]))[0])

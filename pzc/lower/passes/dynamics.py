"""Passes ``condensed-dynamics`` and ``sparse-dynamics``: the plant over the horizon.

Accepts: a finite-state task (one actuator; its node voltage is u(k) = sum_l V_l z[k, l]
         with V_l = b_l, A_l = 0) and its level indicators z[k, l].
Produces: Layout.final_map = (F, f0) with the actuator's named signals at step N equal to
          F @ x + f0, where f0 is completed by the ``initial-state`` pass.
Inverse: none needed (the plant states are not part of the task's answer; the
         scaling pass unscales them).

condensed (eq 2.7): no state variables; s(N) = S A^N x0 + sum_k S A^(N-k-1) B u(k).
sparse (eq 2.3):    continuous x[k] (k = 1..N) with x(k) - A x(k-1) - B u(k-1) = 0;
                    s(N) = S x[N]. Larger, but its rows stay sparse as N grows.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pzc.lower.chain import Lowered, Reduction
from pzc.ir import VarKind
from pzc.lower.rows import triplets


def actuator(task):
    """The one actuator whose plant the dynamics passes write (a level circuit drives
    one actuator; robust scenarios are further loads, see ``final-box``)."""
    (load,) = task.actuators
    return load


def input_columns(lowered: Lowered, node: int = 0) -> sp.csr_matrix:
    """U (N, n_vars) with u = U @ x: the voltage of ``node`` per step, u(k) = sum_l V_l
    z[k, l] with V = the modes' values at that node (A_m = 0, c(k) = b_m)."""
    task, z, ir = lowered.task, lowered.layout.indicators, lowered.ir
    N, L = task.steps, len(task.modes)
    V = task.mode_values()[:, node]
    rows = np.repeat(np.arange(N), L)
    cols = z.start + np.arange(N * L)
    return triplets(rows, cols, np.tile(V, N), (N, ir.n_vars))


class CondensedDynamics(Reduction):
    name = "condensed-dynamics"
    requires = ("indicators",)

    def apply(self, lowered: Lowered):
        task, z = lowered.task, lowered.layout.indicators
        load = actuator(task)
        Phi = task.input_map(load)  # (m, N), eq 2.7
        # F = Phi @ U (input_columns): column z[k, l] is Phi[:, k]·V_l, one product each,
        # written densely; csr_matrix drops the zeros as the sparse product would
        m, V = Phi.shape[0], task.mode_values()[:, load.node]
        dense = np.zeros((m, lowered.ir.n_vars))
        dense[:, z.slice] = (Phi[:, :, None] * V[None, None, :]).reshape(m, -1)
        F = sp.csr_matrix(dense)
        return lowered.with_(lowered.ir.mark_pass(self.name),
                             final_map=(sp.csr_matrix(F), np.zeros(m)), dynamics="condensed"), None


class SparseDynamics(Reduction):
    name = "sparse-dynamics"
    requires = ("indicators",)

    def apply(self, lowered: Lowered):
        task = lowered.task
        load = actuator(task)
        A, B, S = load.plant.A, load.plant.B, load.plant.S
        n, N = A.shape[0], task.steps
        ir, x = lowered.ir.add_vars("x", (N, n), VarKind.CONTINUOUS, -np.inf, np.inf, self.name,
                                    note="x[k-1] is the plant state at step k (x(0) is data)")
        U = input_columns(lowered.with_(ir), load.node)
        I_N = sp.identity(N, format="csr")
        shift = sp.diags(np.ones(N - 1), -1, shape=(N, N), format="csr")
        Xpart = sp.kron(I_N, sp.identity(n)) - sp.kron(shift, sp.csr_matrix(A))
        X = sp.hstack([sp.csr_matrix((N * n, x.start)), Xpart,
                       sp.csr_matrix((N * n, ir.n_vars - x.start - N * n))], format="csr")
        M = X - sp.kron(I_N, sp.csr_matrix(B.reshape(n, 1))) @ U
        ir, rows = ir.add_rows("dynamics", M, 0.0, 0.0, self.name, (N, n),
                               note="x(k) - A x(k-1) - B u(k-1) = 0")
        sel = sp.csr_matrix(([1.0], ([0], [N - 1])), shape=(1, N))
        last = sp.kron(sel, sp.csr_matrix(S))
        F = sp.hstack([sp.csr_matrix((S.shape[0], x.start)), last,
                       sp.csr_matrix((S.shape[0], ir.n_vars - x.start - N * n))], format="csr")
        return lowered.with_(ir.mark_pass(self.name), final_map=(F, np.zeros(S.shape[0])),
                             plant_states=x, dynamics_rows=rows, dynamics="sparse"), None

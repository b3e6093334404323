"""Pass ``final-box`` (``mode-final-box`` on circuits): the final lines of every load as
two-sided rows on its signals at step N; a robust design's scenarios are loads too
(thesis eq 2.14: the same boxes on every worst-case system).

Accepts: finite-state tasks: Layout.final_map (F, f0) of the actuator from the dynamics
         and initial-state passes, and the indicators; circuits: the circuit state c.
Produces: for each load j (driven by node i_j) and final line r with a finite tolerance,
              lo_r - f0_j[r] <= F_j[r] x <= hi_r - f0_j[r],
          where the actuator of a finite-state task uses the dynamics' final map and
          every other load its condensed dynamics on the node voltage (eq 2.7):
          F_j = Phi_j @ u_{i_j}, f0_j = S_j A_j^N x0_j, with u_i(k) = sum_l V_l z[k, l]
          on finite-state tasks and u_i(k) = c[k, i] on circuits. A target-only line
          (tolerance inf, ``minimize error``) is no constraint and gets no row.
          Blocks: finite-state tasks: ``final`` (the actuator, always present, maybe
          empty) and ``scenario_final`` (scenarios x lines, when there are scenarios);
          circuits: one ``final`` block of every load's rows, when there are any.
Inverse: none needed (rows only).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pzc.lower.chain import BothKinds, Lowered
from pzc.lower.passes.dynamics import input_columns
from pzc.lower.rows import pad_columns, selector


def node_columns(lowered: Lowered, node: int) -> sp.csr_matrix:
    """U (N, n_vars) with U @ x = the voltage of ``node`` at steps 0..N-1."""
    if lowered.task.is_finite_state:
        return input_columns(lowered, node)
    c, N = lowered.layout.circuit_state, lowered.task.steps
    return selector(lowered.ir.n_vars, np.arange(N), [c.index(k, node) for k in range(N)], np.ones(N))


def condensed_rows(lowered: Lowered, load) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
    """(rows, lo, hi) of one load's box lines on its condensed dynamics (eq 2.7)."""
    task = lowered.task
    boxes = [r for r in load.final if r.is_box]
    idx = [r.signal for r in boxes]
    phi, free = task.input_map(load), task.free_response(load)
    A = sp.csr_matrix(phi[idx]) @ node_columns(lowered, load.node)
    return (sp.csr_matrix(A), np.array([r.lo for r in boxes], float) - free[idx],
            np.array([r.hi for r in boxes], float) - free[idx])


class FinalBox(BothKinds):
    names = ("final-box", "mode-final-box")

    def __init__(self, finite_state: bool):
        super().__init__(finite_state)
        self.requires = ("final_map", "indicators") if finite_state else ("circuit_state",)

    def apply(self, lowered: Lowered):
        apply = self._finite_state if self.finite_state else self._circuit
        return lowered.with_(apply(lowered).mark_pass(self.name)), None

    def _finite_state(self, lowered: Lowered):
        """The actuator's rows on the dynamics' final map, then each scenario's."""
        task, ir = lowered.task, lowered.ir
        F, f0 = lowered.layout.final_map
        (actuator,) = task.actuators
        boxes = [row for row in actuator.final if row.is_box]
        idx = [row.signal for row in boxes]
        lo = np.array([row.lo for row in boxes], dtype=float) - f0[idx]
        hi = np.array([row.hi for row in boxes], dtype=float) - f0[idx]
        ir, _ = ir.add_rows("final", sp.csr_matrix(pad_columns(F, ir.n_vars)[idx]), lo, hi,
                            self.name, (len(idx),),
                            note="signals at step N inside their tolerance boxes")
        if not task.scenarios or not boxes:
            return ir
        parts = [condensed_rows(lowered.with_(ir), load) for load in task.scenarios]
        A, lo, hi = (sp.vstack([p[0] for p in parts], format="csr"),
                     np.concatenate([p[1] for p in parts]), np.concatenate([p[2] for p in parts]))
        ir, _ = ir.add_rows("scenario_final", A, lo, hi, self.name, (len(task.scenarios), len(boxes)),
                            note="the final boxes on each worst-case system (eq 2.14)")
        return ir

    def _circuit(self, lowered: Lowered):
        """Every load's rows (actuators and scenarios) in one block."""
        parts = [condensed_rows(lowered, load) for load in lowered.task.loads]
        ir = lowered.ir
        if sum(p[0].shape[0] for p in parts):
            A = sp.vstack([p[0] for p in parts], format="csr")
            ir, _ = ir.add_rows("final", A, np.concatenate([p[1] for p in parts]),
                                np.concatenate([p[2] for p in parts]), self.name,
                                (A.shape[0],), note="each load's signals at step N inside their boxes")
        return ir

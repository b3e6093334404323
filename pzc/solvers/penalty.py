"""The relaxed penalty method of thesis 2.3.1 (eqs 2.7-2.10) on OSQP, written once over
a :class:`~pzc.task.switched.SwitchedTask`: a heuristic for both kinds of circuit.

Accepts: a switched task with objective "energy", "switches" or "final" (a linear
objective; ``minimize error`` goes to the exact branch and bound of
:mod:`pzc.solvers.osqp_bnb`), an optional charge limit, and for a circuit with a
continuous state (thesis Case 2) its lowered mode MILP (the relaxation is that IR);
a finite-state task (every A_m = 0: a circuit with fixed levels, thesis Case 1) needs
no IR. A two-mode finite-state task must have all four transitions (the on-off circuit
of chapter II); refusals are :class:`BackendRefused`.

Produces: a :class:`~pzc.ir.Solution` with ``levels`` = the mode index per step and
``objective`` in physical units recounted by :meth:`SwitchedTask.objective_value`;
status FEASIBLE when the sequence is legal (mode graph, guards), within the charge limit
and inside every final box on the task's own maps (eq 2.7 on the circuit states, within
the exact solvers' acceptance tolerance), else ERROR "no feasible rounding found". Never
OPTIMAL (a heuristic proves nothing), never INFEASIBLE (failing to round is not a
proof). The independent re-simulation that certifies an answer is the pipeline's, not
this module's.

The penalised problem (``docs/osqp.md``). Mode indicators z[k, m] in [0, 1] relax the
binaries; the objective as pzc counts it stays exact at integral points; the final boxes
become the quadratic penalty of eq 2.9 scaled by the box half-widths,
``w1 * sum_r ((s_r - target_r) / half_r)^2``; the binary penalty of eq 2.10 is taken in
its working form ``4 w2 z (1 - z)`` (the thesis prints ``w2 (v^2 - 1)`` with v = 2z - 1,
which for w2 > 0 is *minimised* at z = 1/2; the penalty that works is its negative,
zero exactly at z in {0, 1} and concave, so the relaxed problem is non-convex, contrary
to the remark after eq 2.10). The convex-concave procedure
(``penalty_relaxations.convex_concave``) replaces the concave term by its tangent at the
iterate, a convex QP solved by one warm-started OSQP object (only the linear term
changes, so OSQP keeps its factorisation); each w2 stage iterates until z moves less than 1e-4, then w2 grows
geometrically from ``w2_start`` to ``w2_end``. The first stage (tiny w2) is almost the
convex relaxation. Three relaxations of the same problem, chosen by the task's
structure:

* :class:`OnOffRelaxation` (finite state, two modes): u(k) = z[k, hi], the input
  V_lo + (V_hi - V_lo) u and the final signals affine in u (eq 2.7), rise and fall
  costs p >= u(k) - u(k-1), q >= u(k-1) - u(k), p, q >= 0: eq 2.8's J = J_C + J_R in its
  supply-energy form (eq 2.5's squared difference would count falls as chargings).
* :class:`EdgeFlowRelaxation` (finite state, other mode counts): flows f[k, e] in
  [0, 1] over the mode graph's edges (holds included), step 0 leaving the initial mode,
  step k leaving where step k-1 arrived, z[k, m] = flows into m; every integral point is
  a legal sequence, the objective is linear in f and exact there, the binary penalty is
  on z, the charge limit a row over the edges' closings.
* :class:`ModeIRRelaxation` (continuous state): the mode MILP itself with its binaries
  in [0, 1] and its final block as the penalty, plus a proximal term (0.1/2)|x - x_t|^2
  (without it each subproblem is an LP in most columns and ADMM needs ~1700 iterations
  per QP, with it ~300). With hull products an integral w makes p = w·c(k-1) exactly.

Methods (``method``): ``faithful`` is the thesis's method as described: one fixed w1
(default 1), the w2 continuation and the closest rounding (u at 1/2; a legal path
maximising sum_k z[k, m_k], a Viterbi over the mode graph, for the other relaxations).
``improved`` (default) runs it for each w1 of a sweep (0.1, 1, 10), reads many legal
roundings off the first stage and the last iterate, repairs them by a best-improvement
local search (``penalty_relaxations.descend``) over legal moves, lexicographic on (box violation +
excess closings, cost), keeps the best over the sweep and then tightens: while the answer
is inside the box with K closings of the supply switch, solve again with at most K - 1
(kept when better). Which roundings, which moves and how the tightening sweeps were
measured per relaxation (``penalty_relaxations.Strategy``, ``docs/osqp.md``; the three
relaxations and the convex-concave procedure live in :mod:`pzc.solvers.penalty_relaxations`).

:class:`PenaltyProblem` is the one problem class: the task as arrays for batched exact
evaluation of many mode sequences, the roundings read off relaxed indicators, the legal
neighbourhoods of the local search. Where a finite-state task allows a cheaper exact
evaluation (the circuit state after a step is the mode's b_m, so every step cost is an
edge constant) it branches on ``task.is_finite_state`` (for circuits with fixed levels;
a mode circuit whose maps happen to be constant keeps the circuit path, see
:func:`relaxation_for`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

import numpy as np

from pzc.ir import Solution, Status
from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.solvers.penalty_relaxations import EdgeFlowRelaxation, ModeIRRelaxation, OnOffRelaxation
from pzc.solvers.exact import final_tolerance

if TYPE_CHECKING:
    from pzc.ir import IRModel
    from pzc.task.switched import SwitchedTask
METHODS = ("improved", "faithful")
NO_ROUNDING = "no feasible rounding found"
#: finite-state moves: cap on the two-segment neighbourhood (cells)
SEGMENT_CELLS = 2 * 10**7
#: circuit moves: cap on the cells (candidates x steps) of the two-step neighbourhood
PAIR_CELLS = 4 * 10**6

@dataclass(frozen=True)
class PenaltySettings:
    """The method's weights and budgets (the osqp back end's constructor arguments)."""

    w1: float = 1.0
    w2_start: float = 1e-2
    w2_end: float = 100.0
    w2_factor: float = 4.0
    max_inner: int = 25  # DC iterations per w2 stage
    enum_coords: int = 10  # on-off: most fractional coordinates enumerated exhaustively
    max_flip_rounds: int = 200  # local-search rounds (and on-off run flips)
    eps: float = 1e-5  # OSQP eps_abs / eps_rel per QP
    max_iter: int = 4000  # OSQP iterations per QP
    improved_w1: tuple = (0.1, 1.0, 10.0)  # the improved method's sweep of w1
    flow_samples: int = 64  # paths sampled from the relaxed indicators or flows

    def weights(self) -> dict:
        return {"w1": self.w1, "w2_start": self.w2_start, "w2_end": self.w2_end,
                "w2_factor": self.w2_factor}

# ---------------------------------------------------------------------- the entry point

def solve_penalty(task: "SwitchedTask", ir: Optional["IRModel"], method: str,
                  settings: PenaltySettings, options: SolveOptions) -> Solution:
    """The relaxed penalty method on ``task`` (the module docstring); ``ir`` is the mode
    MILP for a circuit with a continuous state and unused for a finite-state task."""
    t0 = time.perf_counter()
    prob = PenaltyProblem(task)
    relax = relaxation_for(prob, ir, settings)
    info = {"method": method, "relaxation": relax.name, "weights": settings.weights(),
            "modes": prob.M, "cost_unit": prob.unit}
    run = PenaltyRun(prob, relax, settings, options, t0, info)
    if prob.N == 0:
        sol = run.verdict(np.zeros(0, int), "the free response alone")
    elif method == "faithful":
        sol = run.faithful()
    else:
        sol = run.improved()
    sol.solver = method
    sol.solve_s = time.perf_counter() - t0
    return sol


def relaxation_for(prob: "PenaltyProblem", ir: Optional["IRModel"], settings: PenaltySettings):
    """The relaxation the task's structure calls for (the module docstring). A mode
    circuit whose maps happen to be constant (every A_m = 0, e.g. tests/test_leakage_modes
    case2) keeps the mode-IR relaxation: measured there, 960 nJ (the optimum) with it
    against 1.76 uJ with the on-off relaxation; the finite-state relaxations are for
    circuits with fixed levels (modes of kind "level")."""
    if prob.finite:
        return OnOffRelaxation(prob, settings) if prob.M == 2 else EdgeFlowRelaxation(prob, settings)
    if ir is None:
        raise BackendRefused(
            f"the osqp penalty method relaxes the mode MILP of task {prob.task.name!r}, and "
            "this objective has none (eq 3.12, C·(Vs² - c(k-1)²), is concave in the continuous "
            "circuit state). Use --backend enumerate (the exact mode DP evaluates eq 3.12 on "
            "every sequence), or `energy drawn` for the penalty method")
    return ModeIRRelaxation(ir, prob, settings)


class PenaltyRun:
    """One solve: the faithful or the improved method's loop over a relaxation."""

    def __init__(self, prob, relax, settings: PenaltySettings, options: SolveOptions, t0: float,
                 info: dict):
        self.prob, self.relax, self.settings = prob, relax, settings
        self.options, self.t0, self.info = options, t0, info

    def out_of_time(self) -> bool:
        limit = self.options.time_limit
        return limit is not None and time.perf_counter() - self.t0 > limit

    def faithful(self) -> Solution:
        """Thesis 2.3.1 as described: one w1, the w2 continuation, the closest rounding."""
        relaxed = self.relax.dc(self.settings.w1, self)
        self.info["iterations"] = relaxed.iterations
        self.info["final_fractional"] = self.relax.fractional(relaxed.z_final)
        seq = self.relax.round(relaxed.z_final)
        self.info["rounded_violation"] = float(self.prob.violation(seq))
        return self.verdict(seq, "")

    def improved(self) -> Solution:
        """A DC run per w1 of the sweep, each rounded and repaired; the best over the
        sweep; then the tightening of the relaxation's ``Strategy``."""
        w1s = tuple(self.settings.improved_w1)
        self.info["weights"]["w1"] = list(w1s)
        self.info["iterations"], self.info["repair"] = {}, {}
        best, w1_best = self.sweep(w1s, record=True)
        if best is None:
            self.info["checked"] = False
            return Solution(Status.ERROR, info=self.info, message=f"{NO_ROUNDING}: no legal mode "
                            "sequence was read off the relaxation")
        if self.relax.strategy.tighten:
            best = self.tighten(best, w1s if self.relax.strategy.tighten_sweep else (w1_best,))
        return self.verdict(best, "")

    def sweep(self, w1s, record: bool = False, limit: Optional[int] = None):
        """(the best repaired rounding over the weights w1s, its w1); (None, None) when
        no legal sequence was read off the relaxation. ``limit``: the tightening's
        charge limit for the relaxation."""
        prob, best, w1_best = self.prob, None, None
        for w1 in w1s:
            relaxed = self.relax.dc(w1, self, limit)
            rep = {"rounded_violation": float(prob.violation(self.relax.round(relaxed.z_final)))}
            cand = self.relax.repair(relaxed, rep)
            if record:
                self.info["iterations"][str(w1)], self.info["repair"][str(w1)] = relaxed.iterations, rep
            if cand is not None and (best is None or prob.better(cand, best)):
                best, w1_best = cand, w1
            if self.out_of_time():
                break
        return best, w1_best

    def tighten(self, best: np.ndarray, w1s: tuple) -> np.ndarray:
        """While the answer is inside the box with K > 0 closings of the supply switch,
        solve again with at most K - 1 in the relaxation and in the repair (the problem's
        working limit); kept when better on the task's own (violation, cost)."""
        prob = self.prob
        self.info["tightening"] = []
        task_limit = prob.limit
        while prob.violation(best) == 0.0 and prob.closings(best[None, :])[0] > 0:
            if self.out_of_time():
                break
            limit = int(prob.closings(best[None, :])[0]) - 1
            prob.limit = limit if task_limit is None else min(task_limit, limit)
            found, _ = self.sweep(w1s, limit=limit)
            ok = found is not None and prob.violation(found) == 0.0
            prob.limit = task_limit
            self.info["tightening"].append({"charge_limit": limit,
                                            "w1": w1s[0] if len(w1s) == 1 else list(w1s),
                                            "found": bool(ok)})
            if not ok or not prob.better(found, best):
                break
            best = found
        return best

    def verdict(self, seq: np.ndarray, note: str) -> Solution:
        """FEASIBLE when the sequence is legal, within the charge limit and inside every
        final box on the task's maps; else ERROR with the closest sequence found."""
        prob, seq = self.prob, np.asarray(seq, int)
        violation = float(prob.violation(seq))
        self.info["checked"] = violation == 0.0  # on the task's maps; the pipeline re-checks
        if violation == 0.0:
            return Solution(Status.FEASIBLE, objective=prob.task.objective_value(seq), levels=seq,
                            info=self.info,
                            message="heuristic (relaxed penalty method): feasible, optimality "
                            "not proven" + (f"; {note}" if note else ""))
        self.info["closest_modes"] = [prob.task.modes[int(m)].name for m in seq]
        self.info["closest_violation"] = violation
        return Solution(Status.ERROR, info=self.info,
                        message=f"{NO_ROUNDING} (the relaxed penalty method is a heuristic, this "
                        "is not a proof of infeasibility; --backend highs or enumerate decides it)")


# ------------------------------------------------------------------ the problem class

def best_path(step: np.ndarray, init: int, z: np.ndarray) -> np.ndarray:
    """The path m_0..m_{N-1} of a mode graph from mode ``init`` maximising
    sum_k (step[m_{k-1}, m_k] + z[k, m_k]), m_{-1} = init (Viterbi): ``step`` (M, M) is
    each transition's score, -inf where the graph has no edge. The rounding of both OSQP
    methods (this penalty method and the branch and bound's incumbents)."""
    N, M = z.shape
    val = step[init] + z[0]
    back = np.zeros((N, M), int)
    for k in range(1, N):
        cand = val[:, None] + step
        back[k] = np.argmax(cand, axis=0)
        val = cand[back[k], np.arange(M)] + z[k]
    seq = np.zeros(N, int)
    seq[-1] = int(np.argmax(val))
    for k in range(N - 1, 0, -1):
        seq[k - 1] = back[k, seq[k]]
    return seq


class PenaltyProblem:
    """A switched task as arrays for batched exact evaluation of many mode sequences
    (rows of U): the mode graph with its closings, the final rows (eq 2.7 per load) with
    their acceptance tolerance (the exact solvers' rule, ``enumerate.final_tolerance``)
    and the objective in cost units. ``limit`` is the working charge limit (the
    tightening lowers it)."""

    def __init__(self, task: "SwitchedTask"):
        self.task, self.N, self.M = task, int(task.steps), len(task.modes)
        # the cheaper finite-state evaluation and neighbourhoods are for circuits with
        # fixed levels; see relaxation_for for a mode circuit whose maps are constant
        self.finite = task.is_finite_state and all(m.kind == "level" for m in task.modes)
        M, n = self.M, task.n_nodes
        self.A = np.array([m.A for m in task.modes], float).reshape(M, n, n)
        self.b = np.array([m.b for m in task.modes], float).reshape(M, n)
        self.init = task.mode_index(task.initial_mode)
        self.limit = task.charge_limit
        self.step_ok = np.zeros((M, M), bool)  # [a, b]: b may follow a
        self.CH = np.zeros((M, M))  # closings of the supply switch per edge (eq 3.21)
        self.SW = np.zeros((M, M))  # mode changes per edge
        for a, b, d in task.edges():
            self.step_ok[a, b] = True
            self.CH[a, b], self.SW[a, b] = d["charges"], d["switch"]
        self.is_charge = np.array([task.is_charge(m) for m in range(M)], bool)
        self.guarded = [m for m, mode in enumerate(task.modes) if mode.G.size]
        self.sign = -1.0 if task.sense == "maximize" else 1.0
        self._final_rows()
        if self.finite:
            self._edge_costs()
        else:
            self.W, self.hold = task.energy_weights(), task.hold_energies()
            self.unit = (float(np.max(task.capacitances)) * task.supply**2 or 1.0) \
                if task.objective == "energy" else 1.0

    def _final_rows(self):
        task, N = self.task, self.N
        nodes, Phi, free, rows = [], [], [], []
        for load, phi, fr in zip(task.loads, task.input_maps(), task.free_responses()):
            for row in load.final:
                nodes.append(load.node), Phi.append(phi[row.signal]), free.append(fr[row.signal])
                rows.append(row)
        self.nodes = np.array(nodes, int)
        self.Phi = np.array(Phi, float).reshape(len(nodes), N)
        self.free = np.array(free, float)
        self.lo = np.array([r.lo for r in rows], float)
        self.hi = np.array([r.hi for r in rows], float)
        self.target = np.array([r.target for r in rows], float)
        tol = np.array([r.tolerance for r in rows], float)
        self.eps = final_tolerance(self.lo, self.hi, np.abs(self.free)
                                   + np.abs(self.Phi).sum(axis=1) * self._volt_scale())
        self.half = np.where(tol > 0, tol, np.maximum(self.eps, 1e-300))  # box half-widths

    def _volt_scale(self) -> np.ndarray:
        """Per final row, the largest voltage its node can take: the largest mode value
        on a finite-state task, else max(1, |Vs|, |c0|)."""
        if self.finite:
            return np.array([float(np.max(np.abs(self.b[:, n]))) if self.M else 0.0
                             for n in self.nodes])
        task = self.task
        return np.full(len(self.nodes), max(1.0, abs(task.supply),
                                            float(np.abs(task.c0).max()) if task.n_nodes else 0.0))

    def _edge_costs(self):
        """Finite state: the circuit state after a step is the mode's b, so the cost of
        a step is a constant of its edge (the state part W·c(k-1) folded in, section 3 of
        the structure review); step 0 starts from c0. ``C`` (M, M) and ``C0`` (M,) in
        cost units (the largest step cost), inf where there is no edge."""
        task, M = self.task, self.M
        phys = np.full((M, M), np.inf)
        for a, b, _ in task.edges():
            phys[a, b] = self._step_cost(a, b, self.b[a])
        first = np.array([self._step_cost(self.init, m, task.c0) if self.step_ok[self.init, m]
                          else np.inf for m in range(M)])
        finite = phys[np.isfinite(phys)]
        self.unit = float(np.max(np.abs(finite))) if finite.size and np.max(np.abs(finite)) > 0 else 1.0
        self.step_cost, self.first_cost = phys, first
        self.C, self.C0 = phys / self.unit, first / self.unit

    def _step_cost(self, a: int, b: int, c_prev: np.ndarray) -> float:
        objective = self.task.objective
        if objective == "energy":
            return self.task.step_energy(a, b, c_prev)
        if objective == "switches":
            return float(self.task.edge(a, b)["switch"])
        return 0.0  # "final" and "error" have no per-step part

    # ------------------------------------------------------------------ evaluation
    def _prev(self, U: np.ndarray) -> np.ndarray:
        return np.concatenate([np.full((U.shape[0], 1), self.init), U[:, :-1]], axis=1)

    def run(self, U: np.ndarray) -> np.ndarray:
        """Circuit states c(-1..N-1) per row of U: shape (B, N+1, n), c(-1) = c0."""
        B, n = U.shape[0], self.task.n_nodes
        C = np.empty((B, self.N + 1, n))
        C[:, 0] = self.task.c0
        if self.finite:
            C[:, 1:] = self.b[U]
            return C
        for k in range(self.N):
            m = U[:, k]
            C[:, k + 1] = np.einsum("bij,bj->bi", self.A[m], C[:, k]) + self.b[m]
        return C

    def legal(self, U: np.ndarray, C: Optional[np.ndarray] = None) -> np.ndarray:
        """Mode-graph edges from the initial mode and every guard G c(k-1) <= h."""
        ok = np.all(self.step_ok[self._prev(U), U], axis=1)
        if self.guarded:
            C = self.run(U) if C is None else C
            for g in self.guarded:
                mode = self.task.modes[g]
                hit = U == g  # (B, N)
                slack = np.einsum("gi,bki->bkg", mode.G, C[:, :-1]) - mode.h  # (B, N, g)
                ok &= ~np.any(hit & np.any(slack > 1e-9, axis=2), axis=1)
        return ok

    def signals(self, U: np.ndarray, C: Optional[np.ndarray] = None) -> np.ndarray:
        """The final rows' signals per row of U (eq 2.7), shape (B, rows)."""
        if self.finite:  # the node voltages are the modes' values: one product per node
            s = np.empty((U.shape[0], len(self.nodes)))
            for n in np.unique(self.nodes):
                r = self.nodes == n
                s[:, r] = self.free[None, r] + self.b[U, n] @ self.Phi[r].T
            return s
        C = self.run(U) if C is None else C
        return self.free[None, :] + np.einsum("rk,bkr->br", self.Phi, C[:, 1:, self.nodes])

    def key(self, U: np.ndarray):
        """(violation, cost) per row: box excess beyond the acceptance tolerance in
        half-widths plus excess closings (inf when illegal); cost in cost units, the
        final node value with the sign of a minimisation, or mode changes."""
        C = self.run(U) if (self.guarded or not self.finite or self.task.objective == "final") else None
        s = self.signals(U, C)
        ex = np.maximum(self.lo - self.eps - s, 0.0) + np.maximum(s - self.hi - self.eps, 0.0)
        viol = (ex / self.half).sum(axis=1)
        if self.limit is not None:
            viol = viol + np.maximum(self.closings(U) - self.limit, 0)
        viol = np.where(self.legal(U, C), viol, np.inf)
        return viol, self.cost(U, C)

    def cost(self, U: np.ndarray, C: Optional[np.ndarray] = None) -> np.ndarray:
        prev = self._prev(U)
        if self.task.objective == "final":
            C = self.run(U) if C is None else C
            return self.sign * C[:, -1, self.task.objective_node]
        if self.finite:  # edge constants (inf for an illegal step)
            K = self.C[prev, U]
            if U.shape[1]:
                K[:, 0] = self.C0[U[:, 0]]
            return K.sum(axis=1)
        if self.task.objective == "switches":
            return self.SW[prev, U].sum(axis=1)
        C = self.run(U) if C is None else C
        terms = self.task.energy_terms(C[:, :-1])  # (B, N, n) of c(k-1)
        return (np.einsum("bki,bki->b", self.W[U], terms) + self.hold[U].sum(axis=1)) / self.unit

    def violation(self, seq: np.ndarray) -> float:
        return float(self.key(np.asarray(seq, int)[None, :])[0][0])

    def closings(self, U: np.ndarray) -> np.ndarray:
        """Closings of the supply switch per row (eq 3.21)."""
        return self.CH[self._prev(U), U].sum(axis=1)

    def better(self, a: np.ndarray, b: np.ndarray) -> bool:
        (va, vb), (ca, cb) = self.key(np.stack([a, b]))
        return bool(va < vb or (va == vb and ca < cb))

    # ------------------------------------------------------------------ rounding
    def viterbi(self, z: np.ndarray) -> np.ndarray:
        """The path of the mode graph from the initial mode maximising sum_k z[k, m_k]
        (finite state: ties broken by the lower cost)."""
        N, M = z.shape
        if self.finite:
            edge_cost = self.C[np.isfinite(self.C)]
            tie = 1e-6 / max(1.0, float(np.max(edge_cost)) * N)
            score = np.where(self.step_ok, -tie * np.where(self.step_ok, self.C, 0.0), -np.inf)
        else:
            score = np.where(self.step_ok, 0.0, -np.inf)
        return best_path(score, self.init, z)

    def greedy(self, z: np.ndarray):
        """Step by step the likeliest successor whose guard holds (None at a dead end)."""
        cur, c, seq = self.init, self.task.c0.astype(float), []
        for k in range(self.N):
            allowed = [m for m in np.flatnonzero(self.step_ok[cur]) if self.task.modes[m].allows(c)]
            if not allowed:
                return None
            cur = int(max(allowed, key=lambda m: z[k, m]))
            c = self.task.modes[cur].apply(c)
            seq.append(cur)
        return np.array(seq, int)

    def sample_paths(self, z: np.ndarray, samples: int, rng: np.random.Generator) -> np.ndarray:
        """Paths drawn step by step with probability ~ z among the legal successors."""
        N, M = z.shape
        out = np.zeros((samples, N), int)
        cur = np.full(samples, self.init)
        for k in range(N):
            w = np.where(self.step_ok[cur], np.maximum(z[k], 0.0)[None, :] + 1e-6, 0.0)
            cdf = np.cumsum(w / np.maximum(w.sum(axis=1, keepdims=True), 1e-300), axis=1)
            cur = np.minimum((cdf < rng.random(samples)[:, None]).sum(axis=1), M - 1)
            out[:, k] = cur
        return out

    # ------------------------------------------------------------------ neighbourhoods
    def step_moves(self, seq: np.ndarray) -> list[np.ndarray]:
        """One step set to another mode, and two steps set (a circuit: while the pair
        neighbourhood has at most PAIR_CELLS cells), in step order."""
        N, M = self.N, self.M
        ks, ms = (g.ravel() for g in np.meshgrid(np.arange(N), np.arange(M), indexing="ij"))
        keep = ms != seq[ks]
        ks, ms = ks[keep], ms[keep]
        one = np.repeat(seq[None, :], len(ks), axis=0)
        one[np.arange(len(ks)), ks] = ms
        out = [one]
        i1, i2 = np.triu_indices(len(ks), k=1)
        sel = ks[i1] < ks[i2]
        i1, i2 = i1[sel], i2[sel]
        if i1.size and (self.finite or i1.size * N <= PAIR_CELLS):
            two = np.repeat(seq[None, :], len(i1), axis=0)
            r = np.arange(len(i1))
            two[r, ks[i1]], two[r, ks[i2]] = ms[i1], ms[i2]
            out.append(two)
        return out

    def moves(self, seq: np.ndarray) -> np.ndarray:
        """Every legal neighbour of the local search: :meth:`step_moves` and segments set
        to modes; finite state also two adjacent segments [i, j), [j, m) set to two modes
        (while the neighbourhood has at most SEGMENT_CELLS cells), a circuit also shifts
        (drop a step, insert a mode elsewhere: a pulse slides in time)."""
        out = self.step_moves(seq)
        if self.finite:
            out.append(self._segment_pairs(seq))
            M = np.concatenate(out)
        else:
            out += [self._shifts(seq), self._segments(seq)]
            M = np.unique(np.concatenate(out), axis=0)
        return M[self.legal(M)]

    def _segment_pairs(self, seq: np.ndarray) -> np.ndarray:
        """[i, j) set to l1 and [j, m) to l2 (m = j: one segment)."""
        N, L = self.N, self.M
        i, j, m = (g.ravel() for g in np.meshgrid(np.arange(N), np.arange(N + 1), np.arange(N + 1),
                                                  indexing="ij"))
        sel = (i < j) & (j <= m)
        if sel.sum() * L * L * N > SEGMENT_CELLS:  # long horizons: single segments only
            sel &= m == j
        i, j, m = i[sel], j[sel], m[sel]
        l1 = np.repeat(np.arange(L), L)
        l2 = np.tile(np.arange(L), L)
        i, j, m = np.repeat(i, L * L), np.repeat(j, L * L), np.repeat(m, L * L)
        l1, l2 = np.tile(l1, sel.sum()), np.tile(l2, sel.sum())
        keep = (m > j) | (l2 == 0)  # one segment once, not once per l2
        i, j, m, l1, l2 = i[keep], j[keep], m[keep], l1[keep], l2[keep]
        pos = np.arange(N)[None, :]
        return np.where((pos >= i[:, None]) & (pos < j[:, None]), l1[:, None],
                        np.where((pos >= j[:, None]) & (pos < m[:, None]), l2[:, None], seq[None, :]))

    def _shifts(self, seq: np.ndarray) -> np.ndarray:
        """Drop step i and insert mode m before step j (the part between moves by one)."""
        N, M = self.N, self.M
        i, j, m = (g.ravel() for g in np.meshgrid(np.arange(N), np.arange(N), np.arange(M), indexing="ij"))
        sel = i != j
        i, j, m = i[sel], j[sel], m[sel]
        pos = np.arange(N)[None, :]
        src = np.where(pos < np.minimum(i, j)[:, None], pos,
                       np.where(pos >= np.maximum(i, j)[:, None] + 1, pos,
                                np.where((i < j)[:, None], pos + 1, pos - 1)))
        shifted = seq[np.clip(src, 0, N - 1)]
        shifted[np.arange(len(i)), j] = m
        return shifted

    def _segments(self, seq: np.ndarray) -> np.ndarray:
        """Segments [i, j) of length >= 2 set to one mode."""
        N, M = self.N, self.M
        pos = np.arange(N)[None, :]
        i, j = np.triu_indices(N + 1, k=2)
        i, j, m = np.repeat(i, M), np.repeat(j, M), np.tile(np.arange(M), len(i))
        return np.where((pos >= i[:, None]) & (pos < j[:, None]), m[:, None], seq[None, :])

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
to the remark after eq 2.10). The convex-concave procedure (:func:`convex_concave`)
replaces the concave term by its tangent at the iterate, a convex QP solved by one
warm-started OSQP object (only the linear term changes, so OSQP keeps its
factorisation); each w2 stage iterates until z moves less than 1e-4, then w2 grows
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
local search (:func:`descend`) over legal moves, lexicographic on (box violation +
excess closings, cost), keeps the best over the sweep and then tightens: while the answer
is inside the box with K closings of the supply switch, solve again with at most K - 1
(kept when better). Which roundings, which moves and how the tightening sweeps were
measured per relaxation (:class:`Strategy`, ``docs/osqp.md``).

:class:`PenaltyProblem` is the one problem class: the task as arrays for batched exact
evaluation of many mode sequences, the roundings read off relaxed indicators, the legal
neighbourhoods of the local search. Where a finite-state task allows a cheaper exact
evaluation (the circuit state after a step is the mode's b_m, so every step cost is an
edge constant) it branches on ``task.is_finite_state``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Optional

import numpy as np

from pzc.ir import Solution, Status
from pzc.solvers.base import BackendRefused, SolveOptions

if TYPE_CHECKING:
    from pzc.ir import IRModel
    from pzc.task.switched import SwitchedTask

METHODS = ("improved", "faithful")
REL_TOL = 1e-9  # final-box acceptance on the task's maps, the exact solvers' rule
NO_ROUNDING = "no feasible rounding found"
#: finite-state moves: cap on the two-segment neighbourhood (cells)
SEGMENT_CELLS = 2 * 10**7
#: circuit moves: cap on the cells (candidates x steps) of the two-step neighbourhood
PAIR_CELLS = 4 * 10**6
#: circuit repair: the local search starts from this many of the best roundings
REPAIR_STARTS = 4
#: circuit relaxation: weight of the proximal term of each DC subproblem (scaled units)
PROX = 0.1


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


@dataclass(frozen=True)
class Strategy:
    """How the improved method rounds, repairs and tightens on one relaxation (measured
    choices, docs/osqp.md): ``starts`` roundings start the local search; ``tighten``
    repeats the solve with one closing fewer while inside the box; ``tighten_sweep``
    runs every w1 of the sweep in each tightening round (else the best one)."""

    starts: int = 1
    tighten: bool = True
    tighten_sweep: bool = False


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
    run = _Run(prob, relax, settings, options, t0, info)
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
    """The relaxation the task's structure calls for (the module docstring)."""
    if prob.task.is_finite_state:
        return OnOffRelaxation(prob, settings) if prob.M == 2 else EdgeFlowRelaxation(prob, settings)
    if ir is None:
        raise BackendRefused(
            f"the osqp penalty method relaxes the mode MILP of task {prob.task.name!r}, and "
            "this objective has none (eq 3.12, C·(Vs² - c(k-1)²), is concave in the continuous "
            "circuit state). Use --backend enumerate (the exact mode DP evaluates eq 3.12 on "
            "every sequence), or `energy drawn` for the penalty method")
    return ModeIRRelaxation(ir, prob, settings)


class _Run:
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
        sweep; then the tightening of :class:`Strategy`."""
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

class PenaltyProblem:
    """A switched task as arrays for batched exact evaluation of many mode sequences
    (rows of U): the mode graph with its closings, the final rows (eq 2.7 per load) with
    their acceptance tolerance (the exact solvers' rule, ``enumerate.final_tolerance``)
    and the objective in cost units. ``limit`` is the working charge limit (the
    tightening lowers it)."""

    def __init__(self, task: "SwitchedTask"):
        self.task, self.N, self.M = task, int(task.steps), len(task.modes)
        self.finite = task.is_finite_state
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
        self.eps = final_acceptance(self.lo, self.hi, np.abs(self.free)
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
        val = score[self.init] + z[0]
        back = np.zeros((N, M), int)
        for k in range(1, N):
            cand = val[:, None] + score
            back[k] = np.argmax(cand, axis=0)
            val = cand[back[k], np.arange(M)] + z[k]
        seq = np.zeros(N, int)
        seq[-1] = int(np.argmax(val))
        for k in range(N - 1, 0, -1):
            seq[k - 1] = back[k, seq[k]]
        return seq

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


def final_acceptance(lo: np.ndarray, hi: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """How far outside its final box a value may lie and still be accepted: REL_TOL of
    the box's largest magnitude, or of the signal's largest possible magnitude ``scale``
    for a box [0, 0], or REL_TOL itself (the rule of ``enumerate.final_tolerance``,
    restated so that this module needs no other solver)."""
    tol = REL_TOL * np.maximum(np.abs(lo), np.abs(hi))
    tol = np.where(tol > 0, tol, REL_TOL * np.asarray(scale, dtype=float))
    return np.where(tol > 0, tol, REL_TOL)


def descend(prob: PenaltyProblem, best: np.ndarray, moves_of: Callable, max_rounds: int):
    """Best-improvement local search: move to the best of ``moves_of(best)`` (rows) while
    it improves (box violation, then cost, via ``prob.key``); returns (best, rounds)."""
    rounds = 0
    cur = prob.key(best[None, :])
    while rounds < max_rounds:
        rounds += 1
        M = moves_of(best)
        if M.shape[0] == 0:
            break
        k = prob.key(M)
        j = np.lexsort((k[1], k[0]))[0]
        better = k[0][j] < cur[0][0] - 1e-15 or (
            k[0][j] <= cur[0][0] and k[1][j] < cur[1][0] - 1e-12 * max(1.0, abs(cur[1][0])))
        if not better:
            break
        best, cur = M[j].copy(), (k[0][j:j + 1], k[1][j:j + 1])
    return best, rounds


def _best_of(prob: PenaltyProblem, U: np.ndarray) -> np.ndarray:
    """The row of U that is best on (violation, cost), the first one among equals."""
    viol, cost = prob.key(U)
    return U[np.lexsort((cost, viol))[0]].copy()


# ------------------------------------------------------------------ the DC procedure

@dataclass
class Relaxed:
    """What one DC run leaves: the indicators z (N, M) of the first stage (almost the
    convex relaxation) and of the last iterate, the raw iterates behind them (the flows
    of the edge-flow relaxation) and the iteration counts."""

    z_relax: np.ndarray
    z_final: np.ndarray
    x_relax: np.ndarray
    x_final: np.ndarray
    iterations: dict


def convex_concave(solver, solve_kw: dict, q_of: Callable, read: Callable, indicators: Callable,
                   x0: np.ndarray, z0: np.ndarray, settings: PenaltySettings, run: "_Run"):
    """The convex-concave procedure with continuation on w2 (the module docstring):
    each subproblem's linear term is ``q_of(w2, z, x)`` at the iterate; ``read(res.x)``
    gives the next iterate (None when OSQP returned no finite point) and
    ``indicators(x)`` its z. Returns ((x, z) of the first stage, (x, z) of the last
    iterate, iteration counts)."""
    x, z, first = x0, z0, None
    solves, stages, admm, w2 = 0, 0, 0, settings.w2_start
    while True:
        stages += 1
        for _ in range(settings.max_inner):
            solver.update(q=q_of(w2, z, x))
            res = solver.solve(**solve_kw)
            solves, admm = solves + 1, admm + int(res.info.iter)
            x_new = read(res.x)
            if x_new is None:
                break
            x, z_new = x_new, indicators(x_new)
            moved, z = float(np.max(np.abs(z_new - z))), z_new
            if moved < 1e-4:
                break
        if first is None:
            first = (x.copy(), z.copy())
        if w2 >= settings.w2_end or run.out_of_time():
            break
        w2 = min(w2 * settings.w2_factor, settings.w2_end)
    return first, (x, z), {"qp_solves": solves, "admm_iterations": admm, "w2_stages": stages,
                           "w2_final": w2}


def osqp_solver(P, q, A, l, u, eps: float, max_iter: int):
    """One warm-startable OSQP object set up once per DC run (only q changes between the
    subproblems, so OSQP keeps its factorisation); returns (solver, solve() keywords).
    Handles the option names of osqp 0.6 and 1.x."""
    import osqp

    solver = osqp.OSQP()
    new_api = int(str(getattr(osqp, "__version__", "0")).split(".")[0]) >= 1  # osqp 1.x names
    solver.setup(P, np.asarray(q, float).copy(), A, l, u, verbose=False, eps_abs=eps, eps_rel=eps,
                 max_iter=max_iter, warm_starting=True,
                 **({"polishing": True} if new_api else {"polish": True}))
    return solver, ({"raise_error": False} if new_api else {})


def _finite_or_none(x, cols=slice(None)):
    return None if x is None or not np.all(np.isfinite(x[cols])) else x


# ------------------------------------------------------------------ the relaxations

class OnOffRelaxation:
    """Finite state with two modes: u(k) = z[k, hi] in [0, 1] and the rise/fall
    variables p, q of the module docstring, the final signals s = a + G u (eq 2.7), all
    in cost units (one rise costs about 1)."""

    name = "on-off (u in [0, 1])"
    strategy = Strategy(starts=1, tighten=False)

    def __init__(self, prob: PenaltyProblem, settings: PenaltySettings):
        self.prob, self.settings, self.N = prob, settings, prob.N
        task = prob.task
        V = prob.b[:, 0]
        self.lo, self.hi = (0, 1) if V[0] <= V[1] else (1, 0)
        missing = [(a, b) for a in (0, 1) for b in (0, 1) if not prob.step_ok[a, b]]
        if missing:
            names = ", ".join(f"{task.modes[a].name} -> {task.modes[b].name}" for a, b in missing)
            raise BackendRefused(f"the osqp penalty method needs every transition of the on-off "
                                 f"circuit; missing: {names}. Use --backend highs or enumerate")
        lo, hi, c = self.lo, self.hi, prob.step_cost
        h_lo, h_hi = c[lo, lo], c[hi, hi]
        s_rise, s_fall = c[lo, hi] - h_hi, c[hi, lo] - h_lo
        if s_rise < 0 or s_fall < 0:
            raise BackendRefused("the osqp penalty method needs non-negative switching costs")
        unit = max(abs(h_lo), abs(h_hi), s_rise, s_fall) or 1.0
        self.c_u = np.full(self.N, h_hi / unit - h_lo / unit)
        self.c_rise, self.c_fall = s_rise / unit, s_fall / unit
        self.ch_rise, self.ch_fall = prob.CH[lo, hi], prob.CH[hi, lo]
        self.u_init = 1.0 if prob.init == hi else 0.0
        v_lo, v_hi = prob.b[lo, prob.nodes], prob.b[hi, prob.nodes]  # per final row
        self.G = prob.Phi * (v_hi - v_lo)[:, None]
        self.a = prob.free + prob.Phi.sum(axis=1) * v_lo

    def modes_of(self, bits: np.ndarray) -> np.ndarray:
        return np.where(np.asarray(bits, int) == 1, self.hi, self.lo).astype(int)

    def dc(self, w1: float, run: _Run, limit: Optional[int] = None) -> Relaxed:
        import scipy.sparse as sp

        N, prob = self.N, self.prob
        # variables x = [u, p, q]; objective 1/2 x'Px + c'x
        Gs = self.G / prob.half[:, None]
        r = (self.a - prob.target) / prob.half
        P = sp.block_diag([sp.csc_matrix(2.0 * w1 * (Gs.T @ Gs)), sp.csc_matrix((2 * N, 2 * N))],
                          format="csc")
        P = sp.triu(P, format="csc")
        c_base = np.concatenate([self.c_u + 2.0 * w1 * (Gs.T @ r),
                                 np.full(N, self.c_rise), np.full(N, self.c_fall)])
        I = sp.identity(N, format="csc")
        D = sp.identity(N, format="csc") - sp.eye(N, k=-1, format="csc")  # (D u)_k = u_k - u_{k-1}
        Z = sp.csc_matrix((N, N))
        rows = [sp.hstack([I, Z, Z]),            # 0 <= u <= 1
                sp.hstack([-D, I, Z]),           # p - Δ >= 0
                sp.hstack([D, Z, I]),            # q + Δ >= 0
                sp.hstack([Z, I, Z]), sp.hstack([Z, Z, I])]  # p, q >= 0
        init = np.zeros(N)
        init[0] = self.u_init
        lo = [np.zeros(N), -init, init, np.zeros(N), np.zeros(N)]
        hi = [np.ones(N), np.full(N, np.inf), np.full(N, np.inf), np.full(N, np.inf), np.full(N, np.inf)]
        if prob.limit is not None:
            rows.append(sp.hstack([sp.csc_matrix((1, N)), sp.csc_matrix(np.full((1, N), self.ch_rise)),
                                   sp.csc_matrix(np.full((1, N), self.ch_fall))]))
            lo.append(np.array([-np.inf]))
            hi.append(np.array([float(prob.limit)]))
        A = sp.vstack(rows, format="csc")
        solver, kw = osqp_solver(P, c_base, A, np.concatenate(lo), np.concatenate(hi),
                                 self.settings.eps, self.settings.max_iter)

        def q_of(w2, u, _x):
            lin = np.zeros(3 * N)
            lin[:N] = 4.0 * w2 * (1.0 - 2.0 * u)  # tangent of 4 w2 u (1 - u) at u
            return c_base + lin

        def read(x):
            return None if _finite_or_none(x, slice(0, N)) is None else np.clip(x[:N], 0.0, 1.0)

        u0 = np.full(N, 0.5)
        (_, u_relax), (_, u_final), iters = convex_concave(
            solver, kw, q_of, read, lambda u: u, u0, u0, self.settings, run)
        return Relaxed(self._z(u_relax), self._z(u_final), u_relax, u_final, iters)

    def _z(self, u: np.ndarray) -> np.ndarray:
        z = np.empty((len(u), 2))
        z[:, self.hi], z[:, self.lo] = u, 1.0 - u
        return z

    def fractional(self, z: np.ndarray) -> int:
        return int(np.sum(np.abs(z[:, self.hi] - 0.5) < 0.49))

    def round(self, z: np.ndarray) -> np.ndarray:
        """u rounded at 1/2."""
        return self.modes_of(z[:, self.hi] >= 0.5)

    def repair(self, relaxed: Relaxed, info: dict) -> np.ndarray:
        """Enumerate the most fractional coordinates of both iterates (the others rounded),
        then the 1- and 2-step local search, then run flips (drop one pulse, or fill the
        gap between two) each followed by the same local search, kept when better."""
        prob, N = self.prob, self.N
        cands = [(relaxed.x_final >= 0.5).astype(int)[None, :]]
        for u in (relaxed.x_relax, relaxed.x_final):
            R = min(self.settings.enum_coords, N)
            idx = np.argsort(np.abs(u - 0.5), kind="stable")[:R]
            bits = ((np.arange(2**R)[:, None] >> np.arange(R)[None, :]) & 1).astype(int)
            block = np.repeat((u >= 0.5).astype(int)[None, :], 2**R, axis=0)
            block[:, idx] = bits
            cands.append(block)
        U = self.modes_of(np.unique(np.concatenate(cands), axis=0))
        info["enumerated"] = int(U.shape[0])
        best = _best_of(prob, U)
        steps = lambda s: np.concatenate(prob.step_moves(s))  # noqa: E731
        rounds_cap = self.settings.max_flip_rounds
        best, rounds = descend(prob, best, steps, rounds_cap)
        run_moves, improved = 0, True
        while improved and run_moves < rounds_cap:
            improved = False
            for a, b in _runs(best == self.hi):
                trial = best.copy()
                trial[a:b] = np.where(trial[a:b] == self.hi, self.lo, self.hi)
                trial, r = descend(prob, trial, steps, rounds_cap)
                rounds += r
                if prob.better(trial, best):
                    best, improved = trial, True
                    run_moves += 1
                    break
        info["local_search_rounds"], info["run_flips"] = rounds, run_moves
        return best


def _runs(bits: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of every pulse (run of 1s) and of every gap between two pulses."""
    b = np.asarray(bits, int)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], b, [0]])))
    pulses = list(zip(edges[::2], edges[1::2]))
    gaps = [(pulses[i][1], pulses[i + 1][0]) for i in range(len(pulses) - 1)]
    return [(int(a), int(z)) for a, z in pulses + gaps]


class EdgeFlowRelaxation:
    """Finite state, any number of modes: flows f[k, e] over the mode graph's edges (the
    module docstring), the final signals affine in f (s = a + Gf f), costs and closings
    per edge in cost units."""

    name = "edge flows"
    strategy = Strategy(starts=1, tighten=True, tighten_sweep=True)

    def __init__(self, prob: PenaltyProblem, settings: PenaltySettings):
        self.prob, self.settings = prob, settings
        edges = prob.task.edges()
        self.E = len(edges)
        self.src = np.array([a for a, _, _ in edges], int)
        self.dst = np.array([b for _, b, _ in edges], int)
        self.edge_cost = prob.C[self.src, self.dst]
        self.first_cost = np.where(self.src == prob.init, prob.C0[self.dst], self.edge_cost)
        self.edge_charges = prob.CH[self.src, self.dst]
        # per unit flow on edge e at step k: Phi[:, k] * (value of dst(e) on the row's node)
        v_dst = prob.b[self.dst][:, prob.nodes].T  # (rows, E)
        self.Gf = (prob.Phi[:, :, None] * v_dst[:, None, :]).reshape(len(prob.nodes), prob.N * self.E)

    def dc(self, w1: float, run: _Run, limit: Optional[int] = None) -> Relaxed:
        """``limit``: the tightening's charge limit (else the task's, in prob.limit)."""
        import scipy.sparse as sp

        prob = self.prob
        N, E, L = prob.N, self.E, prob.M
        limit = prob.limit if limit is None else limit
        n = N * E  # f[k, e] at k * E + e
        Gs = self.Gf / prob.half[:, None]  # scaled signals per unit flow, (m, n)
        r = (prob.free - prob.target) / prob.half
        P = sp.triu(sp.csc_matrix(2.0 * w1 * (Gs.T @ Gs)), format="csc")
        cost = np.tile(self.edge_cost, N)
        cost[:E] = self.first_cost  # step 0 leaves the initial mode from c0
        c_base = cost + 2.0 * w1 * (Gs.T @ r)
        # z[k, l] = sum of the flows into l at step k: Zm (N L, n)
        into = np.zeros((L, E))
        into[self.dst, np.arange(E)] = 1.0
        outof = np.zeros((L, E))
        outof[self.src, np.arange(E)] = 1.0
        Zm = sp.kron(sp.identity(N), sp.csc_matrix(into), format="csc")
        rows, lo, hi = [sp.identity(n, format="csc")], [np.zeros(n)], [np.ones(n)]
        start = np.zeros(L)
        start[prob.init] = 1.0
        # step 0 leaves the initial mode; step k leaves where step k-1 arrived
        first = sp.hstack([sp.csc_matrix(outof), sp.csc_matrix((L, n - E))])
        rows.append(first), lo.append(start), hi.append(start)
        if N > 1:
            cons = (sp.kron(sp.eye(N - 1, N, k=1), sp.csc_matrix(outof))
                    - sp.kron(sp.eye(N - 1, N), sp.csc_matrix(into)))
            rows.append(cons.tocsc()), lo.append(np.zeros((N - 1) * L)), hi.append(np.zeros((N - 1) * L))
        if limit is not None:
            rows.append(sp.csc_matrix(np.tile(self.edge_charges, N)[None, :]))
            lo.append(np.array([-np.inf])), hi.append(np.array([float(limit)]))
        A = sp.vstack(rows, format="csc")
        solver, kw = osqp_solver(P, c_base, A, np.concatenate(lo), np.concatenate(hi),
                                 self.settings.eps, self.settings.max_iter)

        def q_of(w2, z, _f):
            return c_base + Zm.T @ (w2 * (1.0 - 2.0 * z))  # tangent of w2 sum z (1 - z) at z

        def read(x):
            return None if _finite_or_none(x) is None else np.clip(x, 0.0, 1.0)

        (f_relax, z_relax), (f, z), iters = convex_concave(
            solver, kw, q_of, read, lambda f: np.clip(Zm @ f, 0.0, 1.0), np.zeros(n),
            np.full(N * L, 1.0 / L), self.settings, run)
        return Relaxed(z_relax.reshape(N, L), z.reshape(N, L), f_relax.reshape(N, E),
                       f.reshape(N, E), iters)

    def fractional(self, z: np.ndarray) -> int:
        return int(np.sum((z > 0.01) & (z < 0.99)))

    def round(self, z: np.ndarray) -> np.ndarray:
        return self.prob.viterbi(z)

    def repair(self, relaxed: Relaxed, info: dict) -> np.ndarray:
        """Paths read off the flows, the Viterbi path of z and enumerations of its most
        uncertain steps between their two likeliest modes, then the local search over
        legal moves from the best of them."""
        prob, N = self.prob, self.prob.N
        cands = []
        rng = np.random.default_rng(0)
        for z, f in ((relaxed.z_relax, relaxed.x_relax), (relaxed.z_final, relaxed.x_final)):
            cands.append(self.flow_paths(f, self.settings.flow_samples, rng))
            base = prob.viterbi(z)
            cands.append(base[None, :])
            R = min(self.settings.enum_coords, N)
            srt = np.sort(z, axis=1)
            idx = np.argsort(srt[:, -1] - srt[:, -2], kind="stable")[:R]
            top2 = np.argsort(-z, axis=1, kind="stable")[:, :2]
            bits = ((np.arange(2**R)[:, None] >> np.arange(R)[None, :]) & 1).astype(int)
            block = np.repeat(base[None, :], 2**R, axis=0)
            block[:, idx] = top2[idx, bits]
            cands.append(block)
        U = np.unique(np.concatenate(cands), axis=0)
        U = U[prob.legal(U)]
        info["enumerated"] = int(U.shape[0])
        if U.shape[0] == 0:
            return None
        best, rounds = descend(prob, _best_of(prob, U), prob.moves, self.settings.max_flip_rounds)
        info["local_search_rounds"] = rounds
        return best

    def flow_paths(self, f: np.ndarray, samples: int, rng: np.random.Generator) -> np.ndarray:
        """Legal paths read off the relaxed edge flows f (N, E): the path of the largest
        flow sum (Viterbi over edges) and ``samples`` paths drawn step by step with
        probability proportional to the flows leaving the current mode."""
        N, L, init = f.shape[0], self.prob.M, self.prob.init
        w = np.full((N, L, L), -np.inf)
        w[:, self.src, self.dst] = f
        val = w[0, init].copy()
        back = np.zeros((N, L), int)
        for k in range(1, N):
            cand = val[:, None] + w[k]
            back[k] = np.argmax(cand, axis=0)
            val = cand[back[k], np.arange(L)]
        best = np.zeros(N, int)
        best[-1] = int(np.argmax(val))
        for k in range(N - 1, 0, -1):
            best[k - 1] = back[k, best[k]]
        out = [best]
        prob_w = np.where(np.isfinite(w), np.maximum(w, 0.0) + 1e-9, 0.0)
        for _ in range(samples):
            cur, seq = init, np.zeros(N, int)
            for k in range(N):
                p = prob_w[k, cur]
                cur = int(rng.choice(L, p=p / p.sum()))
                seq[k] = cur
            out.append(seq)
        return np.array(out)


class ModeIRRelaxation:
    """A circuit with a continuous state: the continuous relaxation of the mode IR
    (every column keeps its bounds, the binaries in [0, 1], every row kept except the
    final block, which becomes the eq 2.9 penalty in half-widths), the binary penalty on
    the mode indicators and a proximal term of weight PROX (IR's scaled units:
    indicators in [0, 1], voltages in V)."""

    name = "mode IR (indicators in [0, 1])"

    def __init__(self, ir: "IRModel", prob: PenaltyProblem, settings: PenaltySettings):
        import scipy.sparse as sp

        self.prob, self.settings = prob, settings
        self.strategy = Strategy(starts=REPAIR_STARTS, tighten=prob.task.objective == "energy")
        self.ir, self.N, self.M = ir, prob.N, prob.M
        self.w = ir.var_block("w")
        fb = ir.row_block("final") if any(b.name == "final" for b in ir.row_blocks) else None
        keep = np.ones(ir.n_rows, bool)
        n = ir.n_vars
        if fb is not None:
            keep[fb.slice] = False
            F = sp.csr_matrix(ir.A[fb.slice])
            lo, hi = ir.row_lo[fb.slice], ir.row_hi[fb.slice]
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
            half = np.where(half > 0, half, np.maximum(1e-9 * np.abs(mid), 1e-12))
            self.Fs, self.r = sp.diags(1.0 / half) @ F, -mid / half  # ||Fs x + r||^2
        else:
            self.Fs, self.r = sp.csr_matrix((0, n)), np.zeros(0)
        self.A = sp.vstack([sp.identity(n, format="csr"), ir.A[np.flatnonzero(keep)]], format="csc")
        self.l = np.concatenate([ir.lb, ir.row_lo[keep]])
        self.u = np.concatenate([ir.ub, ir.row_hi[keep]])
        self.c = (-1.0 if ir.sense == "max" else 1.0) * np.asarray(ir.c, float)
        self.rng = np.random.default_rng(0)  # one stream for the whole solve

    def dc(self, w1: float, run: _Run, limit: Optional[int] = None) -> Relaxed:
        """``limit``: at most this many charge *steps* (a linear row on the charge-mode
        indicators; it implies at most that many closings), for the tightening."""
        import scipy.sparse as sp

        n, mu, ws = self.ir.n_vars, PROX, self.w.slice
        P = sp.triu(sp.csc_matrix(2.0 * w1 * (self.Fs.T @ self.Fs)) + mu * sp.identity(n), format="csc")
        q_base = self.c + 2.0 * w1 * (self.Fs.T @ self.r)  # eq 2.9 penalty, linear part
        A, l, u = self.A, self.l, self.u
        if limit is not None:
            row = np.zeros((1, n))
            row[0, ws] = np.tile(self.prob.is_charge.astype(float), self.N)
            A = sp.vstack([A, sp.csr_matrix(row)], format="csc")
            l, u = np.append(l, -np.inf), np.append(u, float(limit))
        solver, kw = osqp_solver(P, q_base, A, l, u, self.settings.eps, self.settings.max_iter)

        def q_of(w2, z, x):
            q = q_base - mu * x  # proximal term mu/2 |x - x_t|^2
            q[ws] += 4.0 * w2 * (1.0 - 2.0 * z)  # tangent of 4 w2 z (1 - z) (eq 2.10)
            return q

        (x_relax, z_relax), (x, z), iters = convex_concave(
            solver, kw, q_of, _finite_or_none, lambda x: np.clip(x[ws], 0.0, 1.0), np.zeros(n),
            np.full(self.N * self.M, 1.0 / self.M), self.settings, run)
        shape = (self.N, self.M)
        return Relaxed(z_relax.reshape(shape), z.reshape(shape), x_relax, x, iters)

    def fractional(self, z: np.ndarray) -> int:
        return int(np.sum((z > 0.01) & (z < 0.99)))

    def round(self, z: np.ndarray) -> np.ndarray:
        return self.prob.viterbi(z)

    def repair(self, relaxed: Relaxed, info: dict):
        """Legal roundings of each z (Viterbi, greedy, sampled paths), then the local
        search over legal moves from the REPAIR_STARTS best of them."""
        prob, cands = self.prob, []
        for z in (relaxed.z_relax, relaxed.z_final):
            cands.append(prob.viterbi(z)[None, :])
            greedy = prob.greedy(z)
            if greedy is not None:
                cands.append(greedy[None, :])
            cands.append(prob.sample_paths(z, self.settings.flow_samples, self.rng))
        U = np.unique(np.concatenate(cands), axis=0)
        U = U[prob.legal(U)]
        info["enumerated"] = int(U.shape[0])
        if U.shape[0] == 0:
            return None
        viol, cost = prob.key(U)
        best, rounds = None, 0
        for start in U[np.lexsort((cost, viol))[:self.strategy.starts]]:
            cand, r = descend(prob, start.copy(), prob.moves, self.settings.max_flip_rounds)
            rounds += r
            if best is None or prob.better(cand, best):
                best = cand
        info["local_search_rounds"] = rounds
        return best

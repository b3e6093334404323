"""The relaxed penalty method of thesis 2.3.1 (eqs 2.7-2.10) on OSQP: a heuristic.

Accepts: a :class:`~pzc.task.plant.DiscreteTask` whose circuit has exactly two
levels with all four transitions (hold low, hold high, rise, fall) -- the on-off
circuit of chapter II -- or any circuit with three or more fixed levels (thesis Case 1
charge recovery, see "Several levels" below); objective "energy" or "switches", an
optional charge limit; two-level circuits missing a transition are refused
(:class:`BackendRefused`). For these the IR is used only for the optional HiGHS
reference. Mode circuits (thesis Case 2, a ModeTask) go to
:mod:`pzc.solvers.osqp_modes`, which relaxes their mode IR. Objective "error" (a
quadratic objective, ``minimize error``) is not a heuristic's job here: it goes to the
exact branch and bound over OSQP relaxations, :mod:`pzc.solvers.osqp_bnb`.

Produces: a :class:`~pzc.ir.Solution` with ``levels`` and ``objective`` (J or number
of switches, recounted on the automaton), status FEASIBLE when the rounded sequence
passes pzc's independent check (:func:`pzc.analysis.simulate.check_sequence`), else
ERROR with "no feasible rounding found". Never OPTIMAL (a heuristic proves nothing)
and never INFEASIBLE (failing to round is not a proof).

The relaxed problem. u(k) in [0, 1] is the relaxed indicator of the high level
(V(k) = V_lo + (V_hi - V_lo) u(k)); the final signals are affine in u (eq 2.7),
``s = a + G u``. Minimised, in cost units (one rise costs 1 on the on-off circuit):

* the objective as pzc counts it (``docs/energy.md``): per step the hold cost of the
  level, plus the rise cost times ``p(k) >= u(k) - u(k-1), p >= 0`` and the fall cost
  times ``q(k) >= u(k-1) - u(k), q >= 0`` -- exact for binary u, convex, and the
  supply-energy form of eq 2.8's J = J_C + J_R (eq 2.5's squared difference would
  count falls as chargings);
* the final-state penalty of eq 2.9, scaled by the tolerances:
  ``w1 * sum_i ((s_i - target_i) / tol_i)^2`` (a box edge costs w1 per signal);
* the binary penalty of eq 2.10 in its working form. With v = 2u - 1 the thesis
  prints ``w2 (v^2 - 1)``; for w2 > 0 that term is *minimised* at v = 0 (u = 1/2), so
  it pulls every input to the middle instead of to {0, 1}. The penalty that works is
  ``w2 (1 - v^2) = 4 w2 u (1 - u)``, zero exactly at u in {0, 1} -- and concave, so
  the relaxed problem is non-convex, contrary to the thesis's remark after eq 2.10.

The non-convex problem is handled by the convex-concave procedure: at the iterate
u_t the concave term is replaced by its tangent, ``4 w2 (1 - 2 u_t) u`` (+ const), a
convex QP solved by OSQP, warm-started from the previous solution (only the linear
term changes between subproblems, so OSQP keeps its factorisation). Each w2 stage
iterates until u moves less than 1e-4; w2 then grows geometrically (continuation)
from ``w2_start`` to ``w2_end``. The first stage with a tiny w2 is (almost) the convex
relaxation.

Methods (``SolveOptions.solver``):

* ``faithful`` -- the thesis's method as described: one fixed w1 (default 1), the w2
  continuation, u rounded at 1/2. Its success depends on the weights (the thesis says
  so in 2.3.2); measured in ``docs/osqp.md``.
* ``improved`` (default) -- the same solve for each w1 of a sweep (default 0.1, 1,
  10), each followed by a repair: the ``enum_coords`` most fractional coordinates of
  the convex relaxation (first stage) and of the final iterate are enumerated
  exhaustively (the others rounded); a best-improvement local search over all 1- and
  2-flips, lexicographic on (box violation, cost), restores feasibility and lowers the
  cost; then run flips (drop one pulse, or fill the gap between two pulses), each
  followed by the same local search, are kept while they end better. Every candidate
  is evaluated exactly on the linear map; the best over the sweep is returned.

Several levels (three or more). The relaxation is over edge flows f[k, e] in [0, 1]
(the share of step k entering along automaton edge e, holds included): the flows of
step 0 leave the initial level and sum to one, those of step k leave where step k-1
arrived (flow conservation), so every integral point is a legal sequence and every
forbidden transition is simply absent (no bilinear term). The indicators are
z[k, l] = flows into l at step k (sum_l z = 1), the input u(k) = sum_l V_l z[k, l],
the objective sum_k,e step_cost(e) f[k, e] (exact on integral points, linear), the
final-state penalty as above, the binary penalty w2 sum z (1 - z) linearised in the
same DC procedure, the charge limit a linear row. Rounding: the legal path maximising
sum_k z[k, l_k] (a Viterbi over the automaton) for ``faithful``; for ``improved`` also
the path of the largest flow sum, 64 paths sampled from the flows (seeded), and
enumerations of the most uncertain steps between their two likeliest levels, then a
best-improvement local search over legal moves only (one or two steps changed, a
segment or two adjacent segments set to levels), lexicographic on (box violation,
cost); then, while the answer is inside the box, the whole solve is repeated with a
charge limit one below its number of external chargings (kept when better).

``info`` reports the weights, iterations (QP solves and stages), the method, the
rounded sequence's box violation before the repair, and -- unless the back end was
made with ``reference=False`` (the benchmark does that, to time the method alone) or
the call passes ``SolveOptions(reference=False)`` (``pzc compile --no-reference``) --
the optimality gap against an exact solver: ``enumerate`` when its half-path count is
small, else direct HiGHS on the IR (5 s limit); ``info["reference"]`` says which, or
why no gap was computed, and ``info["reference_s"]`` how long that solve took (it is
not part of ``solve_s``, the method's own time).
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from pzc.solvers.base import BackendRefused, SolveOptions, modules_available
from pzc.ir import Solution, Status

if TYPE_CHECKING:
    from pzc.task.plant import DiscreteTask
    from pzc.ir import IRModel

METHODS = ("improved", "faithful")
REL_TOL = 1e-9  # final-box acceptance on the linear map, as the enumerate back end
NO_ROUNDING = "no feasible rounding found"
SEGMENT_CELLS = 2 * 10**7  # several levels: cap on the two-segment neighbourhood (cells)
REFERENCE_OFF = "off"  # info["reference"] when the exact reference solve is switched off


def reference_wanted(backend: "OsqpBackend", options: SolveOptions) -> bool:
    """The exact reference solve runs unless the back end (``reference=False``) or the
    call (``SolveOptions(reference=False)``, ``--no-reference``) switches it off."""
    return backend.reference and options.reference


class OsqpBackend:
    name = "osqp"
    description = "relaxed penalty method (thesis 2.3.1) on OSQP, rounded: a heuristic"
    capabilities = frozenset({"integer", "quadratic", "relaxation", "task", "heuristic"})
    requires = ("osqp",)
    default_solver = "improved"

    def __init__(self, w1: float = 1.0, w2_start: float = 1e-2, w2_end: float = 100.0,
                 w2_factor: float = 4.0, max_inner: int = 25, enum_coords: int = 10,
                 max_flip_rounds: int = 200, reference: bool = True,
                 reference_max_half_paths: int = 2**16, eps: float = 1e-5,
                 max_iter: int = 4000, improved_w1: tuple = (0.1, 1.0, 10.0),
                 flow_samples: int = 64):
        self.w1, self.w2_start, self.w2_end, self.w2_factor = w1, w2_start, w2_end, w2_factor
        self.max_inner, self.enum_coords, self.max_flip_rounds = max_inner, enum_coords, max_flip_rounds
        self.reference, self.reference_max_half_paths = reference, reference_max_half_paths
        self.improved_w1 = tuple(improved_w1)  # the improved method's sweep of w1
        self.eps, self.max_iter = eps, max_iter  # OSQP tolerances and iteration cap per QP
        self.flow_samples = flow_samples  # several levels: paths sampled from the relaxed flows

    def available(self) -> bool:
        return modules_available(self.requires)

    # ------------------------------------------------------------------ entry point

    def solve(self, ir: "IRModel", task: "DiscreteTask", options: SolveOptions) -> Solution:
        from pzc.task.switched import ModeTask
        from pzc.task.plant import DiscreteTask

        if getattr(task, "objective", None) == "error" and isinstance(task, DiscreteTask):
            from pzc.solvers.osqp_bnb import solve_error_task  # quadratic: exact B&B

            return solve_error_task(ir, task, options)
        method = options.solver or self.default_solver
        if method not in METHODS:
            raise BackendRefused(f"the osqp back end has the methods {', '.join(map(repr, METHODS))}; "
                                 f"got {method!r}")
        if isinstance(task, ModeTask):  # thesis Case 2: relaxed on the mode IR
            from pzc.solvers.osqp_modes import solve_mode_task

            return solve_mode_task(self, ir, task, method, options)
        if not isinstance(task, DiscreteTask):
            raise BackendRefused("the osqp penalty method handles DiscreteTask and ModeTask; "
                                 f"got {type(task).__name__}")
        t0 = time.perf_counter()
        if len(task.levels) > 2:
            prob = _MultiProblem(task)
            sol = self._solve_multi(prob, method, options, t0)
        else:
            prob = _Problem(task)
            sol = self._solve(prob, method, options, t0)
        sol.solver = method
        sol.solve_s = time.perf_counter() - t0
        if sol.status == Status.FEASIBLE:
            sol.info.update(_reference_gap(ir, task, sol.objective, self.reference_max_half_paths)
                            if reference_wanted(self, options) else {"reference": REFERENCE_OFF})
        return sol

    # ------------------------------------------------------------------ the method

    def _solve(self, prob: "_Problem", method: str, options: SolveOptions, t0: float) -> Solution:
        N = prob.N
        info = {"method": method, "weights": {"w1": self.w1, "w2_start": self.w2_start,
                                              "w2_end": self.w2_end, "w2_factor": self.w2_factor},
                "cost_unit": prob.unit, "tolerance_scaling": prob.tol.tolist()}
        if N == 0:
            levels = np.zeros(0, int)
            return self._finish(prob, levels, info, "the free response alone")
        if method == "faithful":
            u_relax, u_final, iters = self._dc(prob, self.w1, options, t0)
            info["iterations"] = iters
            info["relaxation_fractional"] = int(np.sum(np.abs(u_relax - 0.5) < 0.49))
            info["final_fractional"] = int(np.sum(np.abs(u_final - 0.5) < 0.49))
            rounded = (u_final >= 0.5).astype(int)
            info["rounded_violation"] = float(prob.violation(rounded[None, :])[0])
            return self._finish(prob, rounded, info, "")
        # improved: one DC run per w1 of the sweep, each repaired, the best kept
        info["weights"]["w1"] = list(self.improved_w1)
        info["iterations"], info["repair"] = {}, {}
        best = None
        for w1 in self.improved_w1:
            u_relax, u_final, iters = self._dc(prob, w1, options, t0)
            rounded = (u_final >= 0.5).astype(int)
            rep = {"rounded_violation": float(prob.violation(rounded[None, :])[0])}
            cand = self._repair(prob, [u_relax, u_final], rounded, rep)
            info["iterations"][str(w1)], info["repair"][str(w1)] = iters, rep
            if best is None or prob.better(cand, best):
                best = cand
            if options.time_limit is not None and time.perf_counter() - t0 > options.time_limit:
                break
        return self._finish(prob, best, info, "")

    def _finish(self, prob: "_Problem", u_bits: np.ndarray, info: dict, note: str) -> Solution:
        levels = np.where(np.asarray(u_bits, int) == 1, prob.hi, prob.lo).astype(int)
        return _checked(prob.task, levels, float(prob.violation(np.asarray(u_bits, int)[None, :])[0]),
                        info, note)

    def _dc(self, prob: "_Problem", w1: float, options: SolveOptions, t0: float):
        """Convex-concave procedure with continuation on w2; returns (u of the first
        stage, u of the last iterate, iteration counts)."""
        import scipy.sparse as sp

        N = prob.N
        # variables z = [u, p, q]; objective 1/2 z'Pz + c'z
        Gs = prob.G / prob.tol[:, None]
        r = (prob.a - prob.target) / prob.tol
        Puu = 2.0 * w1 * (Gs.T @ Gs)
        P = sp.block_diag([sp.csc_matrix(Puu), sp.csc_matrix((2 * N, 2 * N))], format="csc")
        P = sp.triu(P, format="csc")
        c_base = np.concatenate([prob.c_u + 2.0 * w1 * (Gs.T @ r),
                                 np.full(N, prob.c_rise), np.full(N, prob.c_fall)])
        I = sp.identity(N, format="csc")
        D = sp.identity(N, format="csc") - sp.eye(N, k=-1, format="csc")  # (D u)_k = u_k - u_{k-1}
        Z = sp.csc_matrix((N, N))
        rows = [sp.hstack([I, Z, Z]),            # 0 <= u <= 1
                sp.hstack([-D, I, Z]),           # p - Δ >= 0
                sp.hstack([D, Z, I]),            # q + Δ >= 0
                sp.hstack([Z, I, Z]), sp.hstack([Z, Z, I])]  # p, q >= 0
        init = np.zeros(N)
        init[0] = prob.u_init
        lo = [np.zeros(N), -init, init, np.zeros(N), np.zeros(N)]
        hi = [np.ones(N), np.full(N, np.inf), np.full(N, np.inf), np.full(N, np.inf), np.full(N, np.inf)]
        if prob.limit is not None:
            rows.append(sp.hstack([sp.csc_matrix((1, N)), sp.csc_matrix(np.full((1, N), prob.ch_rise)),
                                   sp.csc_matrix(np.full((1, N), prob.ch_fall))]))
            lo.append(np.array([-np.inf]))
            hi.append(np.array([float(prob.limit)]))
        A = sp.vstack(rows, format="csc")
        l, h = np.concatenate(lo), np.concatenate(hi)
        solver, solve_kw = osqp_solver(P, c_base, A, l, h, self.eps, self.max_iter)

        u = np.full(N, 0.5)
        u_relax = None
        solves, stages, admm = 0, 0, 0
        w2 = self.w2_start
        while True:
            stages += 1
            for _ in range(self.max_inner):
                lin = np.zeros(3 * N)
                lin[:N] = 4.0 * w2 * (1.0 - 2.0 * u)  # tangent of 4 w2 u (1 - u) at u
                solver.update(q=c_base + lin)
                res = solver.solve(**solve_kw)
                solves += 1
                admm += int(res.info.iter)
                if res.x is None or not np.all(np.isfinite(res.x[:N])):
                    break
                u_new = np.clip(res.x[:N], 0.0, 1.0)
                moved = float(np.max(np.abs(u_new - u)))
                u = u_new
                if moved < 1e-4:
                    break
            if u_relax is None:
                u_relax = u.copy()
            if w2 >= self.w2_end:
                break
            if options.time_limit is not None and time.perf_counter() - t0 > options.time_limit:
                break
            w2 = min(w2 * self.w2_factor, self.w2_end)
        return u_relax, u, {"qp_solves": solves, "admm_iterations": admm, "w2_stages": stages,
                              "w2_final": w2}

    def _repair(self, prob: "_Problem", sources, rounded, info) -> np.ndarray:
        """Enumerate the most fractional coordinates, then 1- and 2-flip local search,
        then run flips (drop a pulse, or fill the gap between two) each followed by the
        same local search, kept when they end better."""
        N = prob.N
        cands = [rounded[None, :]]
        for src in sources:
            R = min(self.enum_coords, N)
            idx = np.argsort(np.abs(src - 0.5), kind="stable")[:R]
            base = (src >= 0.5).astype(int)
            bits = ((np.arange(2**R)[:, None] >> np.arange(R)[None, :]) & 1).astype(int)
            block = np.repeat(base[None, :], 2**R, axis=0)
            block[:, idx] = bits
            cands.append(block)
        U = np.unique(np.concatenate(cands), axis=0)
        key = prob.key(U)
        best = U[np.lexsort((key[1], key[0]))[0]].copy()
        info["enumerated"] = int(U.shape[0])
        pairs = np.array([(i, j) for i in range(N) for j in range(i + 1, N)], dtype=int).reshape(-1, 2)
        best, rounds = self._flips(prob, best, pairs)
        run_moves = 0
        improved = True
        while improved and run_moves < self.max_flip_rounds:
            improved = False
            for a, b in _runs(best):
                trial = best.copy()
                trial[a:b] ^= 1
                trial, r = self._flips(prob, trial, pairs)
                rounds += r
                if prob.better(trial, best):
                    best, improved = trial, True
                    run_moves += 1
                    break
        info["flip_rounds"], info["run_flips"] = rounds, run_moves
        return best

    def _flips(self, prob: "_Problem", best: np.ndarray, pairs: np.ndarray):
        """Best-improvement local search over all 1- and 2-flips, lexicographic on
        (box violation, cost); returns (local optimum, rounds)."""
        N = prob.N

        def flips(b: np.ndarray) -> np.ndarray:
            one = np.repeat(b[None, :], N, axis=0)
            one[np.arange(N), np.arange(N)] ^= 1
            if not pairs.size:
                return one
            two = np.repeat(b[None, :], len(pairs), axis=0)
            two[np.arange(len(pairs)), pairs[:, 0]] ^= 1
            two[np.arange(len(pairs)), pairs[:, 1]] ^= 1
            return np.concatenate([one, two])

        return _descend(prob, best, flips, self.max_flip_rounds)

    # ------------------------------------------------------------------ several levels

    def _solve_multi(self, prob: "_MultiProblem", method: str, options: SolveOptions,
                     t0: float) -> Solution:
        """Several fixed levels: edge flows f[k, e] (convex, exact at integral points),
        the DC procedure on sum_l z (1 - z), a Viterbi rounding to the closest legal
        path, and (improved) a repair by legal moves only."""
        info = {"method": method, "weights": {"w1": self.w1, "w2_start": self.w2_start,
                                              "w2_end": self.w2_end, "w2_factor": self.w2_factor},
                "cost_unit": prob.unit, "tolerance_scaling": prob.tol.tolist(),
                "levels": len(prob.task.levels), "relaxation": "edge flows"}
        if prob.N == 0:
            return _checked(prob.task, np.zeros(0, int), float(prob.violation(np.zeros((1, 0), int))[0]),
                            info, "the free response alone")
        if method == "faithful":
            z_relax, z_final, iters = self._dc_multi(prob, self.w1, options, t0)
            info["iterations"] = iters
            info["final_fractional"] = int(np.sum((z_final[0] > 0.01) & (z_final[0] < 0.99)))
            seq = prob.viterbi(z_final[0])
            info["rounded_violation"] = float(prob.violation(seq[None, :])[0])
            return _checked(prob.task, seq, info["rounded_violation"], info, "")
        info["weights"]["w1"] = list(self.improved_w1)
        info["iterations"], info["repair"] = {}, {}
        best = None
        for w1 in self.improved_w1:
            z_relax, z_final, iters = self._dc_multi(prob, w1, options, t0)
            seq = prob.viterbi(z_final[0])
            rep = {"rounded_violation": float(prob.violation(seq[None, :])[0])}
            cand = self._repair_multi(prob, [z_relax, z_final], rep)
            info["iterations"][str(w1)], info["repair"][str(w1)] = iters, rep
            if best is None or prob.better(cand, best):
                best = cand
            if options.time_limit is not None and time.perf_counter() - t0 > options.time_limit:
                break
        # tightening: while the best answer is inside the box, solve again with at most
        # one external charging fewer (a linear row of the relaxation), kept when better
        info["tightening"] = []
        task_limit = prob.limit
        while prob.violation(best[None, :])[0] == 0.0 and prob.charges(best) > 0:
            if options.time_limit is not None and time.perf_counter() - t0 > options.time_limit:
                break
            limit = int(prob.charges(best)) - 1
            prob.limit = limit if task_limit is None else min(task_limit, limit)
            found = None
            for w1 in self.improved_w1:
                z_relax, z_final, _ = self._dc_multi(prob, w1, options, t0)
                cand = self._repair_multi(prob, [z_relax, z_final], {})
                if prob.violation(cand[None, :])[0] == 0.0 and (found is None or prob.better(cand, found)):
                    found = cand
            prob.limit = task_limit
            info["tightening"].append({"charge_limit": limit, "found": found is not None})
            if found is None or not prob.better(found, best):
                break
            best = found
        return _checked(prob.task, best, float(prob.violation(best[None, :])[0]), info, "")

    def _dc_multi(self, prob: "_MultiProblem", w1: float, options: SolveOptions, t0: float):
        """DC procedure over the edge flows; returns (z of the first stage, z of the last
        iterate, iteration counts), z of shape (N, L)."""
        import scipy.sparse as sp

        N, E, L = prob.N, prob.E, prob.L
        n = N * E  # f[k, e] at k * E + e
        Gs = prob.Gf / prob.tol[:, None]  # scaled signals per unit flow, (m, n)
        r = (prob.a - prob.target) / prob.tol
        P = sp.triu(sp.csc_matrix(2.0 * w1 * (Gs.T @ Gs)), format="csc")
        c_base = np.tile(prob.edge_cost, N) + 2.0 * w1 * (Gs.T @ r)
        # z[k, l] = sum of the flows into l at step k: Zm (N L, n)
        into = np.zeros((L, E))
        into[prob.dst, np.arange(E)] = 1.0
        outof = np.zeros((L, E))
        outof[prob.src, np.arange(E)] = 1.0
        Zm = sp.kron(sp.identity(N), sp.csc_matrix(into), format="csc")
        rows, lo, hi = [sp.identity(n, format="csc")], [np.zeros(n)], [np.ones(n)]
        start = np.zeros(L)
        start[prob.init] = 1.0
        # step 0 leaves the initial level; step k leaves where step k-1 arrived
        first = sp.hstack([sp.csc_matrix(outof), sp.csc_matrix((L, n - E))])
        rows.append(first), lo.append(start), hi.append(start)
        if N > 1:
            cons = (sp.kron(sp.eye(N - 1, N, k=1), sp.csc_matrix(outof))
                    - sp.kron(sp.eye(N - 1, N), sp.csc_matrix(into)))
            rows.append(cons.tocsc()), lo.append(np.zeros((N - 1) * L)), hi.append(np.zeros((N - 1) * L))
        if prob.limit is not None:
            rows.append(sp.csc_matrix(np.tile(prob.edge_charges, N)[None, :]))
            lo.append(np.array([-np.inf])), hi.append(np.array([float(prob.limit)]))
        A = sp.vstack(rows, format="csc")
        l, h = np.concatenate(lo), np.concatenate(hi)
        solver, solve_kw = osqp_solver(P, c_base, A, l, h, self.eps, self.max_iter)

        z = np.full(N * L, 1.0 / L)
        f = np.zeros(n)
        z_relax = f_relax = None
        solves, stages, admm = 0, 0, 0
        w2 = self.w2_start
        while True:
            stages += 1
            for _ in range(self.max_inner):
                lin = Zm.T @ (w2 * (1.0 - 2.0 * z))  # tangent of w2 sum z (1 - z) at z
                solver.update(q=c_base + lin)
                res = solver.solve(**solve_kw)
                solves += 1
                admm += int(res.info.iter)
                if res.x is None or not np.all(np.isfinite(res.x)):
                    break
                f = np.clip(res.x, 0.0, 1.0)
                z_new = np.clip(Zm @ f, 0.0, 1.0)
                moved = float(np.max(np.abs(z_new - z)))
                z = z_new
                if moved < 1e-4:
                    break
            if z_relax is None:
                z_relax, f_relax = z.copy(), f.copy()
            if w2 >= self.w2_end:
                break
            if options.time_limit is not None and time.perf_counter() - t0 > options.time_limit:
                break
            w2 = min(w2 * self.w2_factor, self.w2_end)
        return ((z_relax.reshape(N, L), f_relax.reshape(N, E)), (z.reshape(N, L), f.reshape(N, E)),
                {"qp_solves": solves, "admm_iterations": admm, "w2_stages": stages, "w2_final": w2})

    def _repair_multi(self, prob: "_MultiProblem", sources, info) -> np.ndarray:
        """Legal roundings of the most uncertain steps (each between its two likeliest
        levels, the rest from the Viterbi path), then a best-improvement local search
        over legal moves: one or two steps changed, or a segment set to one level."""
        N = prob.N
        cands = []
        rng = np.random.default_rng(0)
        for z, f in sources:
            cands.append(prob.flow_paths(f, self.flow_samples, rng))
            base = prob.viterbi(z)
            cands.append(base[None, :])
            R = min(self.enum_coords, N)
            srt = np.sort(z, axis=1)
            idx = np.argsort(srt[:, -1] - srt[:, -2], kind="stable")[:R]
            top2 = np.argsort(-z, axis=1, kind="stable")[:, :2]
            bits = ((np.arange(2**R)[:, None] >> np.arange(R)[None, :]) & 1).astype(int)
            block = np.repeat(base[None, :], 2**R, axis=0)
            block[:, idx] = top2[idx, bits]
            cands.append(block)
        U = np.unique(np.concatenate(cands), axis=0)
        U = U[prob.legal(U)]
        key = prob.key(U)
        best = U[np.lexsort((key[1], key[0]))[0]].copy()
        info["enumerated"] = int(U.shape[0])
        best, rounds = _descend(prob, best, prob.moves, self.max_flip_rounds)
        info["local_search_rounds"] = rounds
        return best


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


def _descend(prob, best: np.ndarray, moves_of, max_rounds: int):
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


def _checked(task: "DiscreteTask", levels: np.ndarray, violation: float, info: dict,
             note: str) -> Solution:
    """FEASIBLE when the level sequence is legal, within the charge limit, inside the box
    on the linear map and passes pzc's independent check; else ERROR."""
    from pzc.analysis.simulate import check_sequence, sequence_cost

    levels = np.asarray(levels, int)
    cost = sequence_cost(task, levels)
    objective = cost.energy_J if task.objective == "energy" else float(cost.switches)
    within_limit = task.charge_limit is None or cost.charges <= task.charge_limit
    inside = violation == 0.0
    check = check_sequence(task, levels) if (cost.legal and within_limit and inside) else None
    info["checked"] = bool(check is not None and check.ok)
    if check is not None and check.ok:
        return Solution(Status.FEASIBLE, objective=objective, levels=levels, info=info,
                        message="heuristic (relaxed penalty method): feasible, optimality not proven"
                        + (f"; {note}" if note else ""))
    info["closest_levels"] = levels.tolist()
    info["closest_violation"] = float(violation)
    return Solution(Status.ERROR, info=info,
                    message=f"{NO_ROUNDING} (the relaxed penalty method is a heuristic, this "
                    "is not a proof of infeasibility; --backend highs or enumerate decides it)")


def _runs(bits: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of every pulse (run of 1s) and of every gap between two pulses."""
    b = np.asarray(bits, int)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], b, [0]])))
    pulses = list(zip(edges[::2], edges[1::2]))
    gaps = [(pulses[i][1], pulses[i + 1][0]) for i in range(len(pulses) - 1)]
    return [(int(a), int(z)) for a, z in pulses + gaps]


class _Problem:
    """The two-level task as arrays: s = a + G u, costs per step in cost units."""

    def __init__(self, task: "DiscreteTask"):
        self.task = task
        L = len(task.levels)
        if L != 2:
            raise BackendRefused(
                f"the osqp penalty method handles on-off circuits (two levels); circuit "
                f"{task.circuit or '?'} has {L} levels. Use --backend highs (exact) or enumerate")
        V = task.voltages
        self.lo, self.hi = (0, 1) if V[0] <= V[1] else (1, 0)
        edges = {(i, j): d for i, j, d in task.edges()}
        missing = [(a, b) for a in (0, 1) for b in (0, 1) if (a, b) not in edges]
        if missing:
            names = ", ".join(f"{task.levels[a]} -> {task.levels[b]}" for a, b in missing)
            raise BackendRefused(f"the osqp penalty method needs every transition of the on-off "
                                 f"circuit; missing: {names}. Use --backend highs or enumerate")
        lo, hi = self.lo, self.hi

        def c(a, b):
            return task.step_cost(edges[(a, b)], b)

        h_lo, h_hi = c(lo, lo), c(hi, hi)
        s_rise, s_fall = c(lo, hi) - h_hi, c(hi, lo) - h_lo
        if s_rise < 0 or s_fall < 0:
            raise BackendRefused("the osqp penalty method needs non-negative switching costs")
        self.unit = max(abs(h_lo), abs(h_hi), s_rise, s_fall) or 1.0
        self.N = N = int(task.steps)
        self.h_lo, self.h_hi = h_lo / self.unit, h_hi / self.unit
        self.c_rise, self.c_fall = s_rise / self.unit, s_fall / self.unit
        self.c_u = np.full(N, self.h_hi - self.h_lo)
        self.ch_rise = int(edges[(lo, hi)].get("charges", 0))
        self.ch_fall = int(edges[(hi, lo)].get("charges", 0))
        self.limit = task.charge_limit
        self.u_init = 1.0 if task.levels.index(task.initial_level) == hi else 0.0
        free = np.asarray(task.free_response(), float)
        Phi = np.asarray(task.input_map(), float) if N else np.zeros((free.shape[0], 0))
        sig = np.array([r.signal for r in task.final], dtype=int)
        Vlo, Vhi = V[lo], V[hi]
        self.G = Phi[sig] * (Vhi - Vlo)
        self.a = free[sig] + Phi[sig].sum(axis=1) * Vlo
        self.target = np.array([r.target for r in task.final], float)
        self.bl = np.array([r.lo for r in task.final], float)
        self.bh = np.array([r.hi for r in task.final], float)
        scale = np.abs(self.a) + np.abs(self.G).sum(axis=1)
        eps = REL_TOL * np.maximum(np.abs(self.bl), np.abs(self.bh))
        self.eps = np.where(eps > 0, eps, REL_TOL * np.maximum(scale, 1e-300))
        tol = np.array([r.tolerance for r in task.final], float)
        self.tol = np.where(tol > 0, tol, np.maximum(self.eps, 1e-300))

    def violation(self, U: np.ndarray) -> np.ndarray:
        """Box excess per candidate (rows of U), in tolerances, plus charge-limit excess."""
        s = self.a[None, :] + U @ self.G.T
        ex = np.maximum(self.bl[None, :] - self.eps - s, 0.0) + np.maximum(s - self.bh[None, :] - self.eps, 0.0)
        v = (ex / self.tol[None, :]).sum(axis=1)
        if self.limit is not None:
            rises, falls = self._changes(U)
            v = v + np.maximum(self.ch_rise * rises + self.ch_fall * falls - self.limit, 0)
        return v

    def _changes(self, U):
        prev = np.concatenate([np.full((U.shape[0], 1), int(self.u_init)), U[:, :-1]], axis=1)
        d = U - prev
        return (d > 0).sum(axis=1), (d < 0).sum(axis=1)

    def cost(self, U: np.ndarray) -> np.ndarray:
        rises, falls = self._changes(U)
        on = U.sum(axis=1)
        return (self.N - on) * self.h_lo + on * self.h_hi + rises * self.c_rise + falls * self.c_fall

    def better(self, a: np.ndarray, b: np.ndarray) -> bool:
        (va, vb), (ca, cb) = self.key(np.stack([a, b]))
        return bool(va < vb or (va == vb and ca < cb))

    def key(self, U: np.ndarray):
        return self.violation(U), self.cost(U)


class _MultiProblem:
    """A task with several fixed levels as arrays: edges e = (src, dst), their costs and
    charges in cost units, the final signals affine in the flows (s = a + Gf f) and in a
    level sequence (s = a + Phi V[seq])."""

    def __init__(self, task: "DiscreteTask"):
        self.task = task
        self.L = L = len(task.levels)
        edges = task.edges()
        self.E = len(edges)
        self.src = np.array([a for a, _, _ in edges], int)
        self.dst = np.array([b for _, b, _ in edges], int)
        cost = np.array([task.step_cost(d, b) for _, b, d in edges], float)
        self.unit = float(np.max(np.abs(cost))) if cost.size and np.max(np.abs(cost)) > 0 else 1.0
        self.edge_cost = cost / self.unit
        self.edge_charges = np.array([int(d.get("charges", 0)) for _, _, d in edges], float)
        self.C = np.full((L, L), np.inf)  # step cost of a -> b, inf when not an edge
        self.C[self.src, self.dst] = self.edge_cost
        self.CH = np.zeros((L, L))
        self.CH[self.src, self.dst] = self.edge_charges
        self.N = N = int(task.steps)
        self.init = task.levels.index(task.initial_level)
        self.limit = task.charge_limit
        V = task.voltages
        self.V = V
        free = np.asarray(task.free_response(), float)
        Phi = np.asarray(task.input_map(), float) if N else np.zeros((free.shape[0], 0))
        sig = np.array([r.signal for r in task.final], dtype=int)
        self.Phi = Phi[sig]
        self.a = free[sig]
        # per unit flow on edge e at step k: Phi[:, k] * V[dst(e)]
        self.Gf = (self.Phi[:, :, None] * V[self.dst][None, None, :]).reshape(len(sig), N * self.E)
        self.target = np.array([r.target for r in task.final], float)
        self.bl = np.array([r.lo for r in task.final], float)
        self.bh = np.array([r.hi for r in task.final], float)
        scale = np.abs(self.a) + (np.abs(self.Phi) * np.max(np.abs(V))).sum(axis=1)
        eps = REL_TOL * np.maximum(np.abs(self.bl), np.abs(self.bh))
        self.eps = np.where(eps > 0, eps, REL_TOL * np.maximum(scale, 1e-300))
        tol = np.array([r.tolerance for r in task.final], float)
        self.tol = np.where(tol > 0, tol, np.maximum(self.eps, 1e-300))

    def _prev(self, U: np.ndarray) -> np.ndarray:
        return np.concatenate([np.full((U.shape[0], 1), self.init), U[:, :-1]], axis=1)

    def legal(self, U: np.ndarray) -> np.ndarray:
        return np.all(np.isfinite(self.C[self._prev(U), U]), axis=1)

    def violation(self, U: np.ndarray) -> np.ndarray:
        """Box excess per level sequence (rows of U), in tolerances, plus charge-limit excess."""
        s = self.a[None, :] + self.V[U] @ self.Phi.T
        ex = np.maximum(self.bl[None, :] - self.eps - s, 0.0) + np.maximum(s - self.bh[None, :] - self.eps, 0.0)
        v = (ex / self.tol[None, :]).sum(axis=1)
        if self.limit is not None:
            v = v + np.maximum(self.CH[self._prev(U), U].sum(axis=1) - self.limit, 0)
        return v

    def cost(self, U: np.ndarray) -> np.ndarray:
        return self.C[self._prev(U), U].sum(axis=1)  # inf for an illegal sequence

    def charges(self, seq: np.ndarray) -> int:
        return int(self.CH[self._prev(seq[None, :]), seq[None, :]].sum())

    def key(self, U: np.ndarray):
        return self.violation(U), self.cost(U)

    def better(self, a: np.ndarray, b: np.ndarray) -> bool:
        (va, vb), (ca, cb) = self.key(np.stack([a, b]))
        return bool(va < vb or (va == vb and ca < cb))

    def viterbi(self, z: np.ndarray) -> np.ndarray:
        """The legal level sequence closest to the relaxed indicators z (N, L): maximal
        sum_k z[k, l_k] over the automaton's paths, ties broken by the lower cost."""
        N, L = z.shape
        tie = 1e-6 / max(1.0, float(np.max(self.edge_cost)) * N)
        score = np.where(np.isfinite(self.C), -tie * np.where(np.isfinite(self.C), self.C, 0.0), -np.inf)
        val = score[self.init] + z[0]
        back = np.zeros((N, L), int)
        for k in range(1, N):
            cand = val[:, None] + score  # from a to b
            back[k] = np.argmax(cand, axis=0)
            val = cand[back[k], np.arange(L)] + z[k]
        seq = np.zeros(N, int)
        seq[-1] = int(np.argmax(val))
        for k in range(N - 1, 0, -1):
            seq[k - 1] = back[k, seq[k]]
        return seq

    def flow_paths(self, f: np.ndarray, samples: int, rng: np.random.Generator) -> np.ndarray:
        """Legal paths read off the relaxed edge flows f (N, E): the path of the largest
        flow sum (Viterbi over edges) and ``samples`` paths drawn step by step with
        probability proportional to the flows leaving the current level."""
        N, L = f.shape[0], self.L
        w = np.full((N, L, L), -np.inf)
        w[:, self.src, self.dst] = f
        val = w[0, self.init].copy()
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
            cur, seq = self.init, np.zeros(N, int)
            for k in range(N):
                p = prob_w[k, cur]
                cur = int(rng.choice(L, p=p / p.sum()))
                seq[k] = cur
            out.append(seq)
        return np.array(out)

    def moves(self, seq: np.ndarray) -> np.ndarray:
        """Every legal neighbour: one step or two steps set to other levels, or a segment
        [i, j) set to one level, or two adjacent segments [i, j), [j, m) set to two (the
        latter only while the neighbourhood has at most SEGMENT_CELLS cells)."""
        N, L = self.N, self.L
        out = []
        ks, ls = np.meshgrid(np.arange(N), np.arange(L), indexing="ij")
        ks, ls = ks.ravel(), ls.ravel()
        keep = ls != seq[ks]
        ks, ls = ks[keep], ls[keep]
        one = np.repeat(seq[None, :], len(ks), axis=0)
        one[np.arange(len(ks)), ks] = ls
        out.append(one)
        i1, i2 = np.triu_indices(len(ks), k=1)
        sel = ks[i1] < ks[i2]
        i1, i2 = i1[sel], i2[sel]
        if i1.size:
            two = np.repeat(seq[None, :], len(i1), axis=0)
            r = np.arange(len(i1))
            two[r, ks[i1]] = ls[i1]
            two[r, ks[i2]] = ls[i2]
            out.append(two)
        # segments: [i, j) set to l1 and [j, m) to l2 (m = j: one segment)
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
        seg = np.where((pos >= i[:, None]) & (pos < j[:, None]), l1[:, None],
                       np.where((pos >= j[:, None]) & (pos < m[:, None]), l2[:, None], seq[None, :]))
        out.append(seg)
        M = np.concatenate(out)
        return M[self.legal(M)]


def _reference_gap(ir, task, objective: float, max_half_paths: int) -> dict:
    """Optimality gap of the heuristic's objective against an exact back end."""
    from pzc.solvers.enumerate import EnumerateBackend

    t0 = time.perf_counter()
    ref, name = None, None
    try:
        sol = EnumerateBackend(max_half_paths=max_half_paths).solve(None, task, SolveOptions())
        ref, name = sol, "enumerate"
    except BackendRefused:
        if ir is not None and modules_available(("highspy",)):
            from pzc.solvers.highs import HighsBackend
            from pzc.lower.passes.scaling import unscale_objective

            sol = HighsBackend().solve(ir, task, SolveOptions(time_limit=5.0))
            if sol.status == Status.OPTIMAL:
                sol.objective = unscale_objective(ir.scaling, sol.objective)
            ref, name = sol, "highs"
    out = {"reference_s": time.perf_counter() - t0}
    if ref is None:
        out["reference"] = "none: enumeration too large and no IR/HiGHS to compare with"
    elif ref.status != Status.OPTIMAL or ref.objective is None:
        out["reference"] = f"{name}: {ref.status.value}, no gap computed"
    else:
        out["reference"] = name
        out["reference_objective"] = float(ref.objective)
        denom = max(abs(ref.objective), 1e-300)
        out["gap"] = float((objective - ref.objective) / denom)
    return out

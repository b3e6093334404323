"""The relaxed penalty method of thesis 2.3.1 (eqs 2.7-2.10) on OSQP: a heuristic.

Accepts: a :class:`~pzc.compiler.problem.DiscreteTask` whose circuit has exactly two
levels with all four transitions (hold low, hold high, rise, fall) -- the on-off
circuit of chapter II -- objective "energy" or "switches", an optional charge limit.
Circuits with more levels and mode circuits (thesis Case 2) are refused
(:class:`BackendRefused`): one relaxed indicator per level with a sum-to-one row is
not implemented. The IR is used only for the optional HiGHS reference.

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

``info`` reports the weights, iterations (QP solves and stages), the method, the
rounded sequence's box violation before the repair, and -- unless the back end was
made with ``reference=False`` (the benchmark does that, to time the method alone) --
the optimality gap against an exact solver: ``enumerate`` when its half-path count is
small, else direct HiGHS on the IR (5 s limit); ``info["reference"]`` says which, or
why no gap was computed.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from pzc.backends.base import BackendRefused, SolveOptions, modules_available
from pzc.ir import Solution, Status

if TYPE_CHECKING:
    from pzc.compiler.problem import DiscreteTask
    from pzc.ir import IRModel

METHODS = ("improved", "faithful")
REL_TOL = 1e-9  # final-box acceptance on the linear map, as the enumerate back end
NO_ROUNDING = "no feasible rounding found"


class OsqpBackend:
    name = "osqp"
    description = "relaxed penalty method (thesis 2.3.1) on OSQP, rounded: a heuristic"
    capabilities = frozenset({"relaxation"})
    requires = ("osqp",)
    default_solver = "improved"

    def __init__(self, w1: float = 1.0, w2_start: float = 1e-2, w2_end: float = 100.0,
                 w2_factor: float = 4.0, max_inner: int = 25, enum_coords: int = 10,
                 max_flip_rounds: int = 200, reference: bool = True,
                 reference_max_half_paths: int = 2**16, eps: float = 1e-5,
                 max_iter: int = 4000, improved_w1: tuple = (0.1, 1.0, 10.0)):
        self.w1, self.w2_start, self.w2_end, self.w2_factor = w1, w2_start, w2_end, w2_factor
        self.max_inner, self.enum_coords, self.max_flip_rounds = max_inner, enum_coords, max_flip_rounds
        self.reference, self.reference_max_half_paths = reference, reference_max_half_paths
        self.improved_w1 = tuple(improved_w1)  # the improved method's sweep of w1
        self.eps, self.max_iter = eps, max_iter  # OSQP tolerances and iteration cap per QP

    def available(self) -> bool:
        return modules_available(self.requires)

    # ------------------------------------------------------------------ entry point

    def solve(self, ir: "IRModel", task: "DiscreteTask", options: SolveOptions) -> Solution:
        from pzc.compiler.problem import DiscreteTask

        method = options.solver or self.default_solver
        if method not in METHODS:
            raise BackendRefused(f"the osqp back end has the methods {', '.join(map(repr, METHODS))}; "
                                 f"got {method!r}")
        if not isinstance(task, DiscreteTask):
            raise BackendRefused("the osqp penalty method handles circuits with fixed levels only; "
                                 "for a circuit with a continuous state use --backend highs or enumerate")
        t0 = time.perf_counter()
        prob = _Problem(task)
        sol = self._solve(prob, method, options, t0)
        sol.solver = method
        sol.solve_s = time.perf_counter() - t0
        if self.reference and sol.status == Status.FEASIBLE:
            sol.info.update(_reference_gap(ir, task, sol.objective, self.reference_max_half_paths))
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
        from pzc.analysis.simulate import check_sequence, sequence_cost

        task = prob.task
        levels = np.where(np.asarray(u_bits, int) == 1, prob.hi, prob.lo).astype(int)
        cost = sequence_cost(task, levels)
        objective = cost.energy_J if task.objective == "energy" else float(cost.switches)
        within_limit = task.charge_limit is None or cost.charges <= task.charge_limit
        inside = bool(prob.violation(np.asarray(u_bits, int)[None, :])[0] == 0.0)
        check = check_sequence(task, levels) if (cost.legal and within_limit and inside) else None
        info["checked"] = bool(check is not None and check.ok)
        if check is not None and check.ok:
            return Solution(Status.FEASIBLE, objective=objective, levels=levels, info=info,
                            message="heuristic (relaxed penalty method): feasible, optimality not proven"
                            + (f"; {note}" if note else ""))
        info["closest_levels"] = levels.tolist()
        info["closest_violation"] = float(prob.violation(np.asarray(u_bits, int)[None, :])[0])
        return Solution(Status.ERROR, info=info,
                        message=f"{NO_ROUNDING} (the relaxed penalty method is a heuristic, this "
                        "is not a proof of infeasibility; --backend highs or enumerate decides it)")

    def _dc(self, prob: "_Problem", w1: float, options: SolveOptions, t0: float):
        """Convex-concave procedure with continuation on w2; returns (u of the first
        stage, u of the last iterate, iteration counts)."""
        import osqp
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
        solver = osqp.OSQP()
        new_api = int(str(getattr(osqp, "__version__", "0")).split(".")[0]) >= 1  # osqp 1.x names
        solver.setup(P, c_base.copy(), A, l, h, verbose=False, eps_abs=self.eps, eps_rel=self.eps,
                     max_iter=self.max_iter, warm_starting=True,
                     **({"polishing": True} if new_api else {"polish": True}))
        solve_kw = {"raise_error": False} if new_api else {}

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
        rounds = 0
        cur = prob.key(best[None, :])
        while rounds < self.max_flip_rounds:
            rounds += 1
            one = np.repeat(best[None, :], N, axis=0)
            one[np.arange(N), np.arange(N)] ^= 1
            moves = [one]
            if pairs.size:
                two = np.repeat(best[None, :], len(pairs), axis=0)
                two[np.arange(len(pairs)), pairs[:, 0]] ^= 1
                two[np.arange(len(pairs)), pairs[:, 1]] ^= 1
                moves.append(two)
            M = np.concatenate(moves)
            k = prob.key(M)
            j = np.lexsort((k[1], k[0]))[0]
            better = k[0][j] < cur[0][0] - 1e-15 or (
                k[0][j] <= cur[0][0] and k[1][j] < cur[1][0] - 1e-12 * max(1.0, abs(cur[1][0])))
            if not better:
                break
            best, cur = M[j].copy(), (k[0][j:j + 1], k[1][j:j + 1])
        return best, rounds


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


def _reference_gap(ir, task, objective: float, max_half_paths: int) -> dict:
    """Optimality gap of the heuristic's objective against an exact back end."""
    from pzc.backends.enumerate import EnumerateBackend

    t0 = time.perf_counter()
    ref, name = None, None
    try:
        sol = EnumerateBackend(max_half_paths=max_half_paths).solve(None, task, SolveOptions())
        ref, name = sol, "enumerate"
    except BackendRefused:
        if ir is not None and modules_available(("highspy",)):
            from pzc.backends.highs import HighsBackend
            from pzc.compiler.passes.scaling import unscale_objective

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

"""The relaxed penalty method (thesis 2.3.1) on circuits with a continuous state (Case 2).

Accepts: the lowered MILP IR of a :class:`~pzc.task.switched.ModeTask` (thesis eqs
3.16-3.19 as written by :mod:`pzc.lower.modes`: mode indicators ``w[k, m]``,
circuit state ``c``, the products ``p = w·c(k-1)`` in hull or big-M form, the final
box as the row block ``final``) and the task itself; objective "energy" (drawn),
"final" or "switches", an optional charge limit. Without an IR (eq 3.12 on a dynamic
circuit, which no MILP expresses) the task is refused, pointing to ``enumerate``.

Produces: a :class:`~pzc.ir.Solution` with ``levels`` = the mode index per step and
``objective`` in physical units (J, V or a count) recounted by
:meth:`ModeTask.sequence_cost` / :meth:`ModeTask.run`; status FEASIBLE when the sequence
is legal (mode graph and guards), within the charge limit and re-simulated inside every
final box (exactly on the circuit maps, then by pzc's independent check
:func:`pzc.analysis.mode_check.check_modes`), else ERROR "no feasible rounding found".
Never OPTIMAL, never INFEASIBLE: it is a heuristic.

The relaxed problem (all in the IR's scaled units, where one supply charging of a 1 nF
node costs about 1). Every IR variable keeps its bounds, the binaries are relaxed to
[0, 1], and every IR row is kept as a constraint except the final box, which becomes
the quadratic penalty of eq 2.9 scaled by the box half-widths,
``w1 · sum_r ((F_r x - mid_r) / half_r)^2``. The mode indicators get the binary penalty
of eq 2.10 in its working form ``4·w2·z(1 - z)`` (see ``docs/osqp.md`` for the sign):
concave, so handled by the convex-concave procedure of :mod:`pzc.solvers.osqp` (its
tangent at the iterate, one warm-started OSQP object, continuation on w2), here with a
proximal term (0.1/2)·|x - x_t|^2 on every variable: without it each subproblem is an
LP in most columns and OSQP's ADMM needs ~1700 iterations per QP, with it ~300. With hull
products an integral w makes every p exactly w·c(k-1) (the disaggregation and the
per-mode boxes force it), so an integral point of the relaxation *is* a mode sequence
and its circuit trajectory.

Rounding keeps legality: the relaxed indicators z[k, m] are fractional and the
pairwise-exclusion rows only forbid illegal pairs in the integral limit, so z is never
rounded per step. The faithful method takes the legal path maximising sum_k z[k, m_k]
(a Viterbi over the mode graph from the initial mode; guards are checked on the
re-simulated circuit afterwards). The improved method also takes 64 paths sampled step
by step from z restricted to the legal successors (fixed seed) and a greedy
guard-aware path, for the first stage (convex relaxation) and the last iterate of each
w1 of a sweep, then a best-improvement local search (``osqp._descend``), started from
the REPAIR_STARTS best roundings, over legal moves only -- one or two steps set to
other modes, a segment set to one mode, or a shift (drop a step, insert a mode
elsewhere) -- lexicographic on (box violation in half-widths + excess closings, cost),
every candidate simulated exactly on the circuit maps. For the energy objective it
then tightens as the several-level path does: while the answer is inside the box with
K closings of the supply switch, the solve is repeated (the sweep's best w1 only) with
at most K - 1 charge steps in the relaxation and K - 1 closings in the repair, kept
when better. Final rows as a penalty rather than rows: see ``docs/osqp.md``.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.solvers.exact import final_tolerance
from pzc.solvers.osqp import REFERENCE_OFF, reference_wanted
from pzc.ir import Solution, Status

if TYPE_CHECKING:
    from pzc.solvers.osqp import OsqpBackend
    from pzc.task.switched import ModeTask
    from pzc.ir import IRModel

NO_ROUNDING = "no feasible rounding found"
#: seconds the exact mode DP may take to give the reference optimum (info["gap"])
REFERENCE_BUDGET_S = 5.0
#: the local search starts from this many of the best roundings (per w1)
REPAIR_STARTS = 4
#: cap on the cells (candidates x steps) of the two-step neighbourhood per round
PAIR_CELLS = 4 * 10**6


def solve_mode_task(backend: "OsqpBackend", ir: "IRModel", task: "ModeTask", method: str,
                    options: SolveOptions) -> Solution:
    """The osqp back end's entry for a ModeTask; see the module docstring."""
    if ir is None:
        raise BackendRefused(
            f"the osqp penalty method relaxes the mode MILP of task {task.name!r}, and this "
            "objective has none (eq 3.12, C·(Vs² - c(k-1)²), is concave in the continuous "
            "circuit state). Use --backend enumerate (the exact mode DP evaluates eq 3.12 on "
            "every sequence), or `energy drawn` for the penalty method")
    t0 = time.perf_counter()
    prob = ModeProblem(task)
    relax = Relaxation(ir, prob)
    info = {"method": method, "relaxation": "mode IR (indicators in [0, 1])",
            "final_rows": "quadratic penalty (eq 2.9)",
            "weights": {"w1": backend.w1, "w2_start": backend.w2_start, "w2_end": backend.w2_end,
                        "w2_factor": backend.w2_factor},
            "modes": len(task.modes), "cost_unit": prob.unit}
    if prob.N == 0:
        sol = _checked(prob, np.zeros(0, int), info, "the free response alone")
    elif method == "faithful":
        sol = _faithful(backend, relax, prob, options, t0, info)
    else:
        sol = _improved(backend, relax, prob, options, t0, info)
    sol.solver = method
    sol.solve_s = time.perf_counter() - t0
    if sol.status == Status.FEASIBLE:
        sol.info.update(reference_gap(task, sol.objective, options)
                        if reference_wanted(backend, options) else {"reference": REFERENCE_OFF})
    return sol


def _faithful(backend, relax: "Relaxation", prob: "ModeProblem", options, t0, info) -> Solution:
    """Thesis 2.3.1 as described: one w1, the w2 continuation, the closest legal path."""
    (_, z), iters = relax.dc(backend, backend.w1, options, t0)
    info["iterations"] = iters
    info["final_fractional"] = int(np.sum((z > 0.01) & (z < 0.99)))
    seq = prob.viterbi(z)
    info["rounded_violation"] = float(prob.key(seq[None, :])[0][0])
    return _checked(prob, seq, info, "")


def _improved(backend, relax: "Relaxation", prob: "ModeProblem", options, t0, info) -> Solution:
    """A DC run per w1 of the sweep, each rounded to many legal paths and repaired by
    legal moves; the best over the sweep (lexicographic on violation, cost); then the
    charge tightening of the several-level path."""
    info["weights"]["w1"] = list(backend.improved_w1)
    info["iterations"], info["repair"] = {}, {}
    rng = np.random.default_rng(0)
    best, w1_best = _sweep(backend, relax, prob, options, t0, rng, info, backend.improved_w1)
    if best is None:
        info["checked"] = False
        return Solution(Status.ERROR, info=info, message=f"{NO_ROUNDING}: no legal mode sequence "
                        "was read off the relaxation")
    if prob.task.objective == "energy":
        best = _tighten(backend, relax, prob, options, t0, rng, best, w1_best, info)
    return _checked(prob, best, info, "")


def _sweep(backend, relax, prob, options, t0, rng, info, w1s, charge_steps=None):
    """(the best repaired rounding over the weights w1s, its w1); (None, None) when no
    legal sequence was read off the relaxation."""
    best = w1_best = None
    for w1 in w1s:
        (z_relax, z_final), iters = relax.dc(backend, w1, options, t0, charge_steps)
        rep = {"rounded_violation": float(prob.key(prob.viterbi(z_final)[None, :])[0][0])}
        cand = _repair(backend, prob, [z_relax, z_final], rng, rep)
        if info is not None:
            info["iterations"][str(w1)], info["repair"][str(w1)] = iters, rep
        if cand is not None and (best is None or prob.better(cand, best)):
            best, w1_best = cand, w1
        if _out_of_time(options, t0):
            break
    return best, w1_best


def _tighten(backend, relax, prob, options, t0, rng, best, w1, info):
    """While the answer is inside the box with K > 0 closings of the supply switch, solve
    again (with the sweep's best w1 only) with at most K - 1 charge *steps* in the
    relaxation (a linear row; it implies at most K - 1 closings) and K - 1 closings in
    the repair; kept when better on the task's own (violation, cost)."""
    info["tightening"] = []
    task_limit = prob.limit
    while prob.key(best[None, :])[0][0] == 0.0 and prob.closings(best[None, :])[0] > 0:
        if _out_of_time(options, t0):
            break
        limit = int(prob.closings(best[None, :])[0]) - 1
        prob.limit = limit if task_limit is None else min(task_limit, limit)
        found, _ = _sweep(backend, relax, prob, options, t0, rng, None, (w1,), charge_steps=limit)
        ok = found is not None and prob.key(found[None, :])[0][0] == 0.0
        prob.limit = task_limit
        info["tightening"].append({"charge_limit": limit, "w1": w1, "found": bool(ok)})
        if not ok or not prob.better(found, best):
            break
        best = found
    return best


def _out_of_time(options: SolveOptions, t0: float) -> bool:
    return options.time_limit is not None and time.perf_counter() - t0 > options.time_limit


def _repair(backend, prob: "ModeProblem", sources, rng, info):
    """Legal roundings of each z (Viterbi, greedy, sampled paths), the best of them, then
    the best-improvement local search over legal moves."""
    from pzc.solvers.osqp import _descend

    cands = []
    for z in sources:
        cands.append(prob.viterbi(z)[None, :])
        greedy = prob.greedy(z)
        if greedy is not None:
            cands.append(greedy[None, :])
        cands.append(prob.sample_paths(z, backend.flow_samples, rng))
    U = np.unique(np.concatenate(cands), axis=0)
    U = U[prob.legal(U)]
    info["enumerated"] = int(U.shape[0])
    if U.shape[0] == 0:
        return None
    viol, cost = prob.key(U)
    best, rounds = None, 0
    for start in U[np.lexsort((cost, viol))[:REPAIR_STARTS]]:  # the best few roundings
        cand, r = _descend(prob, start.copy(), prob.moves, backend.max_flip_rounds)
        rounds += r
        if best is None or prob.better(cand, best):
            best = cand
    info["local_search_rounds"] = rounds
    return best


def _checked(prob: "ModeProblem", seq: np.ndarray, info: dict, note: str) -> Solution:
    """FEASIBLE when the sequence is legal, within the charge limit, inside every box on the
    circuit maps and passes the independent check (ODE integration); else ERROR."""
    from pzc.analysis.mode_check import check_modes

    task, seq = prob.task, np.asarray(seq, int)
    violation = float(prob.key(seq[None, :])[0][0])
    check = check_modes(task, seq) if violation == 0.0 and task.legal(seq) else None
    info["checked"] = bool(check is not None and check.ok)
    if info["checked"]:
        return Solution(Status.FEASIBLE, objective=prob.value(seq), levels=seq, info=info,
                        message="heuristic (relaxed penalty method on the mode relaxation): "
                        "feasible, optimality not proven" + (f"; {note}" if note else ""))
    info["closest_modes"] = [task.modes[int(m)].name for m in seq]
    info["closest_violation"] = violation
    return Solution(Status.ERROR, info=info,
                    message=f"{NO_ROUNDING} (the relaxed penalty method is a heuristic, this is "
                    "not a proof of infeasibility; --backend highs or enumerate decides it)")


def reference_gap(task: "ModeTask", objective: float, options: SolveOptions) -> dict:
    """Relative distance to the exact optimum of the mode DP, when it answers within
    REFERENCE_BUDGET_S: (objective - optimum) / |optimum| when minimising, (optimum -
    objective) / |optimum| when maximising -- >= 0 and 0 at the optimum either way."""
    from pzc.solvers.dp_circuit import SOLVER_NAME, solve_circuit

    t0 = time.perf_counter()
    budget = REFERENCE_BUDGET_S if options.time_limit is None else min(REFERENCE_BUDGET_S,
                                                                        options.time_limit)
    try:
        ref = solve_circuit(task, SolveOptions(time_limit=budget))
    except BackendRefused as exc:
        return {"reference": f"none: {str(exc).split(';')[0]}",
                "reference_s": time.perf_counter() - t0}
    out = {"reference_s": time.perf_counter() - t0}
    if ref.status != Status.OPTIMAL or ref.objective is None:
        out["reference"] = f"{SOLVER_NAME}: {ref.status.value}, no gap computed"
        return out
    sign = -1.0 if task.sense == "maximize" else 1.0
    out.update(reference=SOLVER_NAME, reference_objective=float(ref.objective),
               gap=float(sign * (objective - ref.objective) / max(abs(ref.objective), 1e-300)))
    return out


class Relaxation:
    """The continuous relaxation of the mode IR with the final rows as a penalty, and
    the DC procedure on the binary penalty of the mode indicators. ``prox`` weighs the
    proximal term of each DC subproblem (in the IR's scaled units: indicators in [0, 1],
    voltages in V)."""

    def __init__(self, ir: "IRModel", prob: "ModeProblem", prox: float = 0.1):
        import scipy.sparse as sp

        self.ir, self.N, self.M = ir, prob.N, len(prob.task.modes)
        self.w = ir.structure.one_hot  # the mode indicators w[k, m]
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
        self.prox = prox
        self.is_charge = prob.is_charge

    def dc(self, backend, w1: float, options: SolveOptions, t0: float, charge_steps=None):
        """Convex-concave procedure with continuation on w2 (osqp._dc on the IR); returns
        ((z of the first stage, z of the last iterate), iteration counts), z (N, M)."""
        import scipy.sparse as sp

        from pzc.solvers.osqp import osqp_solver

        n, mu = self.ir.n_vars, self.prox
        P = sp.triu(sp.csc_matrix(2.0 * w1 * (self.Fs.T @ self.Fs)) + mu * sp.identity(n), format="csc")
        q_base = self.c + 2.0 * w1 * (self.Fs.T @ self.r)  # eq 2.9 penalty, linear part
        x = np.zeros(n)
        A, l, u = self.A, self.l, self.u
        if charge_steps is not None:  # sum of the charge-mode indicators <= charge_steps
            row = np.zeros((1, n))
            row[0, self.w.slice] = np.tile(self.is_charge.astype(float), self.N)
            A = sp.vstack([A, sp.csr_matrix(row)], format="csc")
            l, u = np.append(l, -np.inf), np.append(u, float(charge_steps))
        solver, kw = osqp_solver(P, q_base, A, l, u, backend.eps, backend.max_iter)
        ws = self.w.slice
        z = np.full(self.N * self.M, 1.0 / self.M)
        z_relax, solves, stages, admm, w2 = None, 0, 0, 0, backend.w2_start
        while True:
            stages += 1
            for _ in range(backend.max_inner):
                q = q_base - mu * x  # proximal term mu/2 |x - x_t|^2
                q[ws] += 4.0 * w2 * (1.0 - 2.0 * z)  # tangent of 4 w2 z (1 - z) (eq 2.10)
                solver.update(q=q)
                res = solver.solve(**kw)
                solves, admm = solves + 1, admm + int(res.info.iter)
                if res.x is None or not np.all(np.isfinite(res.x)):
                    break
                x = res.x
                z_new = np.clip(res.x[ws], 0.0, 1.0)
                moved, z = float(np.max(np.abs(z_new - z))), z_new
                if moved < 1e-4:
                    break
            if z_relax is None:
                z_relax = z.copy()
            if w2 >= backend.w2_end or _out_of_time(options, t0):
                break
            w2 = min(w2 * backend.w2_factor, backend.w2_end)
        shape = (self.N, self.M)
        return ((z_relax.reshape(shape), z.reshape(shape)),
                {"qp_solves": solves, "admm_iterations": admm, "w2_stages": stages, "w2_final": w2})


class ModeProblem:
    """A ModeTask as arrays for batched exact evaluation of many mode sequences (rows of
    U): the circuit maps, the mode graph, the final rows and their acceptance tolerance
    (the rule of the exact solvers, ``exact.final_tolerance``)."""

    def __init__(self, task: "ModeTask"):
        self.task, self.N, M, n = task, int(task.steps), len(task.modes), task.n_nodes
        self.A = np.array([m.A for m in task.modes], float).reshape(M, n, n)
        self.b = np.array([m.b for m in task.modes], float).reshape(M, n)
        self.W = task.energy_weights()
        self.hold = task.hold_energies()  # (M,) eq 3.13 per sample in the mode
        self.init = task.mode_index(task.initial_mode)
        self.step_ok = np.zeros((M, M), bool)  # [a, b]: b may follow a
        for a, ss in enumerate(task.successors()):
            self.step_ok[a, ss] = True
        self.is_charge = np.array([task.is_charge(m) for m in range(M)], bool)
        self.guarded = [m for m, mode in enumerate(task.modes) if mode.G.size]
        self._final_rows()
        self.sign = -1.0 if task.sense == "maximize" else 1.0
        self.limit = task.charge_limit  # the working limit (tightening lowers it)
        if task.objective == "energy":
            self.unit = float(np.max(task.capacitances)) * task.supply**2 or 1.0
        else:
            self.unit = 1.0

    def _final_rows(self):
        task, N = self.task, self.N
        nodes, Phi, free, lo, hi = [], [], [], [], []
        for load, phi, fr in zip(task.loads, task.input_maps(), task.free_responses()):
            for row in load.final:
                nodes.append(load.node), Phi.append(phi[row.signal]), free.append(fr[row.signal])
                lo.append(row.lo), hi.append(row.hi)
        self.nodes = np.array(nodes, int)
        self.Phi = np.array(Phi, float).reshape(len(nodes), N)
        self.free, self.lo, self.hi = (np.array(v, float) for v in (free, lo, hi))
        vscale = max(1.0, abs(task.supply), float(np.abs(task.c0).max()) if task.n_nodes else 0.0)
        self.eps = final_tolerance(self.lo, self.hi, np.abs(self.free) + np.abs(self.Phi).sum(axis=1) * vscale)
        half = 0.5 * (self.hi - self.lo)
        self.half = np.where(half > 0, half, self.eps)

    # ------------------------------------------------------------------ evaluation
    def _prev(self, U: np.ndarray) -> np.ndarray:
        return np.concatenate([np.full((U.shape[0], 1), self.init), U[:, :-1]], axis=1)

    def run(self, U: np.ndarray) -> np.ndarray:
        """Circuit states c(-1..N-1) per row of U: shape (B, N+1, n), c(-1) = c0."""
        B, n = U.shape[0], self.task.n_nodes
        C = np.empty((B, self.N + 1, n))
        C[:, 0] = self.task.c0
        for k in range(self.N):
            m = U[:, k]
            C[:, k + 1] = np.einsum("bij,bj->bi", self.A[m], C[:, k]) + self.b[m]
        return C

    def legal(self, U: np.ndarray, C: np.ndarray | None = None) -> np.ndarray:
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

    def key(self, U: np.ndarray):
        """(violation, cost) per row: box excess beyond the acceptance tolerance in
        half-widths plus excess closings (inf when illegal); cost in cost units (one
        charging ~ 1), the final node value with the sign of a minimisation, or changes."""
        C = self.run(U)
        s = self.free[None, :] + np.einsum("rk,bkr->br", self.Phi, C[:, 1:, self.nodes])
        ex = np.maximum(self.lo - self.eps - s, 0.0) + np.maximum(s - self.hi - self.eps, 0.0)
        viol = (ex / self.half).sum(axis=1)
        prev = self._prev(U)
        if self.limit is not None:
            viol = viol + np.maximum(self.closings(U) - self.limit, 0)
        viol = np.where(self.legal(U, C), viol, np.inf)
        if self.task.objective == "final":
            cost = self.sign * C[:, -1, self.task.objective_node]
        elif self.task.objective == "switches":
            cost = (U != prev).sum(axis=1).astype(float)
        else:
            terms = self.task.energy_terms(C[:, :-1])  # (B, N, n) of c(k-1)
            cost = (np.einsum("bki,bki->b", self.W[U], terms) + self.hold[U].sum(axis=1)) / self.unit
        return viol, cost

    def closings(self, U: np.ndarray) -> np.ndarray:
        """Closings of the supply switch per row (a charge mode after a non-charge one)."""
        return (self.is_charge[U] & ~self.is_charge[self._prev(U)]).sum(axis=1)

    def better(self, a: np.ndarray, b: np.ndarray) -> bool:
        (va, vb), (ca, cb) = self.key(np.stack([a, b]))
        return bool(va < vb or (va == vb and ca < cb))

    def value(self, seq: np.ndarray) -> float:
        """The objective in physical units, recounted by the task's own maps."""
        return self.task.objective_value(seq)

    # ------------------------------------------------------------------ rounding
    def viterbi(self, z: np.ndarray) -> np.ndarray:
        """The path of the mode graph from the initial mode maximising sum_k z[k, m_k]."""
        N, M = z.shape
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

    def moves(self, seq: np.ndarray) -> np.ndarray:
        """Legal neighbours: one step set to another mode, two steps set (while the pair
        neighbourhood has at most PAIR_CELLS cells), or a segment [i, j) set to one mode."""
        N, M = self.N, len(self.task.modes)
        ks, ms = (g.ravel() for g in np.meshgrid(np.arange(N), np.arange(M), indexing="ij"))
        keep = ms != seq[ks]
        ks, ms = ks[keep], ms[keep]
        one = np.repeat(seq[None, :], len(ks), axis=0)
        one[np.arange(len(ks)), ks] = ms
        out = [one]
        i1, i2 = np.triu_indices(len(ks), k=1)
        sel = ks[i1] < ks[i2]
        i1, i2 = i1[sel], i2[sel]
        if i1.size and i1.size * N <= PAIR_CELLS:
            two = np.repeat(seq[None, :], len(i1), axis=0)
            r = np.arange(len(i1))
            two[r, ks[i1]], two[r, ks[i2]] = ms[i1], ms[i2]
            out.append(two)
        # shifts: drop step i and insert mode m before step j (the part between moves by
        # one step, so a pulse can slide in time)
        i, j, m = (g.ravel() for g in np.meshgrid(np.arange(N), np.arange(N), np.arange(M), indexing="ij"))
        sel = i != j
        i, j, m = i[sel], j[sel], m[sel]
        pos = np.arange(N)[None, :]
        src = np.where(pos < np.minimum(i, j)[:, None], pos,
                       np.where(pos >= np.maximum(i, j)[:, None] + 1, pos,
                                np.where((i < j)[:, None], pos + 1, pos - 1)))
        shifted = seq[np.clip(src, 0, N - 1)]
        shifted[np.arange(len(i)), j] = m
        out.append(shifted)
        i, j = np.triu_indices(N + 1, k=2)  # segments of length >= 2
        i, j, m = np.repeat(i, M), np.repeat(j, M), np.tile(np.arange(M), len(i))
        out.append(np.where((pos >= i[:, None]) & (pos < j[:, None]), m[:, None], seq[None, :]))
        U = np.unique(np.concatenate(out), axis=0)
        return U[self.legal(U)]

"""The three relaxations of the relaxed penalty method (:mod:`pzc.solvers.penalty`),
the convex-concave procedure they share and the local search their repairs run.

Each relaxation has ``dc(w1, run, limit)`` (one DC run with continuation on w2, eq 2.10
in its working form), ``round(z)`` (the closest rounding of the faithful method),
``fractional(z)`` and ``repair(relaxed, info)`` (the improved method's roundings and
local search), and a :class:`Strategy`. They evaluate candidates only through the
problem class, :class:`pzc.solvers.penalty.PenaltyProblem`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Optional

import numpy as np

from pzc.solvers.base import BackendRefused

if TYPE_CHECKING:
    from pzc.ir import IRModel
    from pzc.solvers.penalty import PenaltyProblem, PenaltySettings, PenaltyRun

#: circuit repair: the local search starts from this many of the best roundings
REPAIR_STARTS = 4
#: circuit relaxation: weight of the proximal term of each DC subproblem (scaled units)
PROX = 0.1

@dataclass(frozen=True)
class Strategy:
    """How the improved method rounds, repairs and tightens on one relaxation (measured
    choices, docs/osqp.md): ``starts`` roundings start the local search; ``tighten``
    repeats the solve with one closing fewer while inside the box; ``tighten_sweep``
    runs every w1 of the sweep in each tightening round (else the best one)."""

    starts: int = 1
    tighten: bool = True
    tighten_sweep: bool = False



def descend(prob: "PenaltyProblem", best: np.ndarray, moves_of: Callable, max_rounds: int):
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


def _best_of(prob: "PenaltyProblem", U: np.ndarray) -> np.ndarray:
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
                   x0: np.ndarray, z0: np.ndarray, settings: "PenaltySettings", run: "PenaltyRun"):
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

    def __init__(self, prob: "PenaltyProblem", settings: "PenaltySettings"):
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

    def dc(self, w1: float, run: "PenaltyRun", limit: Optional[int] = None) -> Relaxed:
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

    def __init__(self, prob: "PenaltyProblem", settings: "PenaltySettings"):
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

    def dc(self, w1: float, run: "PenaltyRun", limit: Optional[int] = None) -> Relaxed:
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

    def __init__(self, ir: "IRModel", prob: "PenaltyProblem", settings: "PenaltySettings"):
        import scipy.sparse as sp

        self.prob, self.settings = prob, settings
        self.strategy = Strategy(starts=REPAIR_STARTS, tighten=prob.task.objective == "energy")
        self.ir, self.N, self.M = ir, prob.N, prob.M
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
        self.rng = np.random.default_rng(0)  # one stream for the whole solve

    def dc(self, w1: float, run: "PenaltyRun", limit: Optional[int] = None) -> Relaxed:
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

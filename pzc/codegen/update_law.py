"""The on-board law of a sensor-scheduling task: thesis chapter IV's update, as stored sequences.

Reading of the thesis used here (section 4.1 and 4.4.2.4). Between measurements the
controller applies the open-loop sequence of step 1 (eq 4.17; section 4.1: "updating
input sequences more often than the number of measurements doesn't provide any
additional benefit"). At an update time T_u it knows the estimate x̂(T_u): the
measurements folded in by the intermittent Kalman filter (eqs 4.4-4.6, 4.20, 4.21) and
predicted to T_u with the inputs applied (eq 4.3). The update is the binary remainder
u(T_u .. N-1) minimising the estimated weighted final error (eq 4.7, with the weight W of
4.4)

    e_u(x̂) = (A^m x̂ + Σ_j A^{m-1-j} B u_j - x_d)' W (... ),   m = N - T_u.

The thesis stores "a library of on-off updates on-board" (4.4.2.4) and, when memory is
limited, the most probable of them (Fig 4.11). Here the law takes x̂(T_u) itself (the
state the on-board filter holds, not the raw measurement y of Figs 4.9-4.10, so one law
serves one or several measurements and any delay) and returns the stored sequence of
least e_u(x̂). Each e_u is a quadratic in x̂ whose quadratic part is common to all
sequences, so, expanded about a centre μ (x̂ = μ + δ),

    e_u(μ + δ) = e_u(μ) + g_u·δ + δ'H'Hδ,   g_u = -2 H'(q(μ) - p_u),   H = M A^m,

(W = M'M, q(μ) = M (x_d - A^m μ), p_u = M G u as in pzc.analysis.sensing_solve) and the
argmin over the stored sequences is the argmin of the affine scores e_u(μ) + g_u·δ: n
multiply-adds per stored sequence. The argmin over *all* 2^m sequences is exact where the
optimum is stored.

Which sequences are stored. The estimate at the first update has a known Gaussian
distribution (eq 4.19 with the step-1 inputs: mean A^{T_u} x0 + Σ A^{T_u-1-i} B u(i),
covariance A^d [Cov x(T_l) - P_{T_l/T_l}] A'^d, d = T_u - T_l, the last measurement T_l <=
T_u). Write x̂ = μ + L t with L L' that covariance (t has rank(L) entries, one per
independent measurement, so one scalar measurement gives a segment). The cell of sequence
u (where it is the optimum) is the polytope {t : score_u <= score_v for all v}. Its
probability under t ~ N(0, I) is exact for one measurement (the cell is an interval of t:
Fig 4.9's bars) and estimated from seeded draws otherwise; its distance from the centre,
κ_u = min ||t|| over the cell, is exact for one measurement and one LP per sequence
otherwise (a 64-gon norm for two, the max norm beyond: each at most the Euclidean norm, so
κ_u never overstates the distance). The law stores the most probable cells within
:data:`RADIUS` (6 standard deviations, the exact range of the interval tables), at most
:data:`SEQUENCE_LIMIT` (64) sequences in all: Fig 4.11's choice. It is proved exact on the
ellipsoid ||t|| < κ*, κ* the distance of the nearest cell left out (every cell meeting it
is stored), which holds the estimate with probability at least chi²_d(κ*²); the
probability that the optimum is stored is the stored cells' sum. A table whose 2^m
sequences fit the budget is stored whole (exact for every x̂). Later updates (their
estimate depends on the first update's integer choice, so it is not Gaussian) are stored
whole, within the budget, or refused.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError

#: stored sequences in all tables at most (the issue's on-board budget)
SEQUENCE_LIMIT = 64
#: the proved region never needs to reach beyond this many standard deviations
RADIUS = 6.0
#: an update with more remaining steps than this is refused (2^m cells, one LP each)
MAX_UPDATE_STEPS = 12
#: directions of the polygon norm for a two-dimensional estimate
POLYGON = 64
#: seeded draws that estimate the cells' probabilities of a multi-dimensional estimate
PROBABILITY_SAMPLES, PROBABILITY_SEED = 200_000, 0


@dataclass(frozen=True)
class UpdateTable:
    """The stored sequences of one update step, in the order the C law scans them."""

    step: int  # T_u
    centre: np.ndarray  # (n,) μ
    axes: np.ndarray  # (n, d) L: x̂ = μ + L t
    offset: np.ndarray  # (C,) e_u(μ)
    slope: np.ndarray  # (C, n) g_u
    plans: np.ndarray  # (C, m) mode indices u(T_u .. N-1)
    candidates: int  # 2^m
    radius: float  # κ*: exact for ||t|| <= radius (inf: every sequence stored, exact everywhere)
    #: P(the estimate's optimum is stored): "exact" (one measurement, Gaussian cell
    #: measures) or "sampled" (with its "draws"), and "lower_bound" = chi²_d(radius²)
    probability: dict

    def __len__(self) -> int:
        return int(self.offset.shape[0])

    def region_json(self) -> dict:
        return {"step": self.step, "centre": self.centre.tolist(), "axes": self.axes.tolist(),
                "candidates": self.candidates, "stored": len(self),
                "radius_sd": None if np.isinf(self.radius) else float(self.radius),
                "exact": "for every estimate" if np.isinf(self.radius) else
                         f"for every estimate within {self.radius:.4g} standard deviations of the mean",
                "probability_optimum_stored": self.probability}


@dataclass(frozen=True)
class UpdateLaw:
    """The chapter-IV law of one task: the nominal sequence and a table per update step."""

    task: str
    plant: object  # pzc.analysis.sensing.StochasticPlant
    state: tuple[str, ...]  # pzc_state_names: the actuator's states (the estimate x̂)
    actions: tuple[str, ...]  # mode names
    on: int  # mode index of the on level
    off: int
    nominal: np.ndarray  # (N,) mode indices of step 1
    tables: tuple[UpdateTable, ...]

    kind = "update"

    @property
    def steps(self) -> int:
        return int(self.plant.N)

    @property
    def sequences(self) -> int:
        return int(sum(len(t) for t in self.tables))

    def table_at(self, k: int) -> Optional[UpdateTable]:
        return next((t for t in self.tables if t.step == k), None)

    def modes(self, bits: np.ndarray) -> np.ndarray:
        return np.where(np.asarray(bits) == 1, self.on, self.off).astype(int)

    def bits(self, modes) -> np.ndarray:
        return (np.asarray(modes) == self.on).astype(np.uint8)

    def decide(self, k: int, x: np.ndarray) -> np.ndarray:
        """The plan the C law returns at update step k from the estimate x (double)."""
        t = self.table_at(k)
        score = t.offset + t.slope @ (np.asarray(x, float) - t.centre)
        return t.plans[int(np.argmin(score))]


def _refuse(code: Code, message: str, span, expected: str, help: str = "") -> PzcError:
    """A positioned diagnostic; E-refused (the method's limit, the input stands) exits 1
    as :class:`pzc.codegen.law.LawRefused` does."""
    from pzc.codegen.law import LawRefused

    kind = LawRefused if code is Code.REFUSED else PzcError
    return kind(Diagnostic(code, message, span, expected=expected, help=help))


def require_update(t) -> None:
    """The law decides at the task's updates: a sensing task with `updates 0` has none
    (refused at its sensor line, before any solve)."""
    if t.sensing.updates < 1:
        raise _refuse(Code.UNSUPPORTED, f"task '{t.name}' has no update (`updates 0`): the on-board "
                      "law decides at the updates", t.spans.get("sensor", t.span),
                      "`updates 1` or more (thesis 4.2: b >= 1)",
                      "remove `updates 0`; the open-loop sequence alone needs no law (`pzc solve`)")


def estimate_distribution_at(plant, times, nominal_bits, T_u: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of x̂(T_u) when every input before T_u is the nominal one (eq
    4.19 propagated with eq 4.3): the exact distribution at the first update."""
    from pzc.analysis.sensing.kalman import predict, prior_covariance, schedule_covariances

    seen = [int(t) for t in times if t <= T_u]
    last = seen[-1]
    post = schedule_covariances(plant, seen).posteriors[0, -1]
    Ad = np.linalg.matrix_power(plant.A, T_u - last)
    cov = Ad @ (prior_covariance(plant, last) - post) @ Ad.T
    mean = predict(plant, plant.x0, np.asarray(nominal_bits, float)[:T_u] * plant.u_on)
    return mean, 0.5 * (cov + cov.T)


def principal_axes(cov: np.ndarray) -> np.ndarray:
    """L with L L' = cov over its numerically non-zero eigenvalues (n, d)."""
    lam, V = np.linalg.eigh(cov)
    keep = lam > 1e-10 * max(float(lam.max()), 1e-300)
    return V[:, keep] * np.sqrt(lam[keep])


def scores(plant, m: int, centre: np.ndarray):
    """(offset e_u(μ) (2^m,), slope g_u (2^m, n), bits (2^m, m)) for every sequence u."""
    from pzc.analysis.sensing_solve.problem import ReSolveProblem, decode, subset_points

    prob = ReSolveProblem.create(plant.A, plant.B, plant.u_on, plant.W, m, plant.x_d)
    p = subset_points(prob.columns())  # (2^m, r): M G u, bit j of the index = u_j
    H = prob.M @ prob.Am
    q = prob.M @ (plant.x_d - prob.Am @ centre)
    resid = q[None, :] - p
    offset = np.einsum("ur,ur->u", resid, resid)
    slope = -2.0 * resid @ H
    return offset, slope, decode(np.arange(1 << m), m)


def _norm_rows(d: int) -> np.ndarray:
    """Unit directions U of the norm ||t||_U = max U t used for the cell distances: exact
    for d = 1, a circumscribed 64-gon for d = 2, the max norm beyond (each <= ||t||_2)."""
    if d == 1:
        return np.array([[1.0], [-1.0]])
    if d == 2:
        a = 2 * np.pi * np.arange(POLYGON) / POLYGON
        return np.column_stack([np.cos(a), np.sin(a)])
    return np.vstack([np.eye(d), -np.eye(d)])


def line_cells(g: np.ndarray, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi): the interval of t where each sequence is the optimum on the line
    x̂ = μ + L t of one scalar measurement (score_u = offset_u + g_u t); lo > hi for none."""
    C = len(g)
    lo, hi = np.full(C, np.inf), np.full(C, -np.inf)
    for i in range(C):  # score_i <= score_j:  (g_i - g_j) t <= offset_j - offset_i
        D, rhs = g[i] - g, offset - offset[i]
        if np.any((D == 0) & (rhs < 0)):
            continue
        neg, pos = D < 0, D > 0
        lo[i] = np.max(rhs[neg] / D[neg]) if neg.any() else -np.inf
        hi[i] = np.min(rhs[pos] / D[pos]) if pos.any() else np.inf
    return lo, hi


def cell_distances(offset: np.ndarray, slope: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """κ_u: the least ||t||_U over the cell of each sequence in t (x̂ = μ + L t); inf where
    the cell misses the estimate's subspace. One scalar measurement (d = 1): from the exact
    interval of t; otherwise one LP each (HiGHS)."""
    G = slope @ axes  # (C, d)
    C, d = G.shape
    out = np.full(C, np.inf)
    if d == 1:
        lo, hi = line_cells(G[:, 0], offset)
        ok = lo <= hi
        out[ok] = np.where((lo[ok] <= 0) & (hi[ok] >= 0), 0.0, np.minimum(np.abs(lo[ok]), np.abs(hi[ok])))
        return out
    from scipy.optimize import linprog

    U = _norm_rows(d)
    A_norm = np.hstack([U, -np.ones((len(U), 1))])
    for i in range(C):
        A = np.vstack([np.hstack([G[i] - G, np.zeros((C, 1))]), A_norm])
        b = np.concatenate([offset - offset[i], np.zeros(len(U))])
        res = linprog(np.r_[np.zeros(d), 1.0], A_ub=A, b_ub=b, bounds=[(None, None)] * d + [(0, None)],
                      method="highs")
        if res.status == 0:
            out[i] = max(float(res.fun), 0.0)
    return out


def cell_probabilities(offset: np.ndarray, slope: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, bool]:
    """(P(sequence u is the optimum at the estimate), exact?): the Gaussian measure of each
    cell, t ~ N(0, I). One scalar measurement: exact, from the cell intervals (Fig 4.9's
    bars); otherwise the frequencies of PROBABILITY_SAMPLES seeded draws."""
    G = slope @ axes
    if G.shape[1] == 1:
        from scipy.stats import norm

        lo, hi = line_cells(G[:, 0], offset)
        return np.where(lo <= hi, norm.cdf(hi) - norm.cdf(np.minimum(lo, hi)), 0.0), True
    t = np.random.default_rng(PROBABILITY_SEED).standard_normal((PROBABILITY_SAMPLES, G.shape[1]))
    best = np.concatenate([np.argmin(offset[None, :] + c @ G.T, axis=1)
                           for c in np.array_split(t, max(1, PROBABILITY_SAMPLES // 4096))])
    return np.bincount(best, minlength=len(offset)) / PROBABILITY_SAMPLES, False


def choose(kappa: np.ndarray, prob: np.ndarray, budget: int) -> tuple[np.ndarray, float]:
    """(indices stored, proved radius κ*) when the sequences exceed ``budget``: the most
    probable cells within RADIUS (Fig 4.11: the likeliest updates are stored first; ties by
    distance), and κ* the distance of the nearest cell left out: every cell meeting the
    ellipsoid ||t|| < κ* is stored, so the law is exact there."""
    near = np.flatnonzero(kappa <= RADIUS)
    ranked = near[np.lexsort((kappa[near], -prob[near]))]
    keep = np.sort(ranked[:budget])
    out = np.setdiff1d(np.arange(len(kappa)), keep)
    return keep, float(kappa[out].min()) if len(out) else np.inf


def build_update_law(found, t, level_task, progress=None) -> UpdateLaw:
    """The law of sensing task ``t`` from its schedule ``found`` (pzc.analysis.sensing:
    step 1's nominal sequence, the measurement and update times); raises a positioned
    PzcError where the task lacks what the law needs."""
    from scipy.stats import chi2

    span = t.spans.get("sensor", t.span)
    plant = found.plant
    require_update(t)
    volts = level_task.mode_values()[:, level_task.actuators[0].node]
    on, off = int(np.argmax(volts)), int(np.argmin(volts))
    first, later = found.update_times[0], found.update_times[1:]
    budget = SEQUENCE_LIMIT - sum(2 ** (plant.N - T) for T in later)
    if budget < 1:
        worst = later[0]
        raise _refuse(Code.UNSUPPORTED, f"the update at step {worst} of task '{t.name}' leaves "
                      f"{plant.N - worst} steps ({2 ** (plant.N - worst)} sequences): a later update's "
                      "estimate depends on the first update's choice, so its sequences are stored "
                      f"whole, and they exceed the {SEQUENCE_LIMIT} the law stores", span,
                      f"later updates with at most {SEQUENCE_LIMIT} sequences in all",
                      "move the later measurements towards the end, or use fewer `updates`")
    if plant.N - first > MAX_UPDATE_STEPS:
        raise _refuse(Code.REFUSED, f"the first update of task '{t.name}' (step {first}) leaves "
                      f"{plant.N - first} steps: 2^{plant.N - first} cells, over the law's limit of "
                      f"{MAX_UPDATE_STEPS} steps", span, f"an update at most {MAX_UPDATE_STEPS} steps "
                      "before the end", "measure later or add a `delay`")
    tables = []
    for i, T in enumerate(found.update_times):
        m = plant.N - T
        centre, cov = estimate_distribution_at(plant, found.times, found.nominal, T)
        axes = principal_axes(cov)
        offset, slope, bits = scores(plant, m, centre)
        if i == 0 and len(offset) > budget:
            kappa = cell_distances(offset, slope, axes)
            cell_p, exact_p = cell_probabilities(offset, slope, axes)
            keep, radius = choose(kappa, cell_p, budget)
            stored_p = float(cell_p[keep].sum())
            bound = float(chi2.cdf(radius ** 2, axes.shape[1])) if np.isfinite(radius) else 1.0
            prob = ({"exact": stored_p} if exact_p else {"sampled": stored_p, "draws": PROBABILITY_SAMPLES})
            prob["lower_bound"] = bound
        else:
            keep, radius, prob = np.arange(len(offset)), np.inf, {"exact": 1.0, "lower_bound": 1.0}
        order = keep[np.argsort(offset[keep], kind="stable")]  # the likeliest optimum first
        tables.append(UpdateTable(T, centre, axes, offset[order], slope[order],
                                  np.where(bits[order] == 1, on, off).astype(np.int16),
                                  len(offset), radius, prob))
        if progress:
            progress(i + 1, len(found.update_times))
    state = tuple(f"{level_task.actuators[0].name}.{s}" for s in level_task.actuators[0].plant.signal_names)
    nominal = np.where(np.asarray(found.nominal) == 1, on, off).astype(np.int16)
    return UpdateLaw(t.name, plant, state, tuple(level_task.mode_names), on, off, nominal, tuple(tables))

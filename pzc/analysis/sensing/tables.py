"""On-board update tables (thesis 4.4.2.4, Figs 4.9-4.11).

After a single measurement y at T_l the estimate is affine in y (eq 4.4 with the
nominal inputs before T_l), and so is x̂(T_u) (eq 4.3): the optimal update is piecewise
constant in y. :func:`interval_table` finds the pieces exactly — the measurement axis
is scanned finely over ±``span`` innovation standard deviations, every change of the
optimal sequence is refined by bisection — and gives each piece its probability from
y ~ N(C x̂⁻(T_l), C P C' + R). A microcontroller then stores the upper ends of the
intervals and one bit pattern each, and looks the measurement up. The partition is
exact inside the scanned range (``exact_range``, ±6 standard deviations: all but 2e-9
of the probability); the end intervals are extended to ±inf so that every measurement
finds an entry.

With several measurements or sensors the measurement space has more dimensions;
:func:`sampled_table` then counts the distinct updates the Monte Carlo needed.
Both give the cumulative probability that the optimal update is among the k most
likely stored ones (Fig 4.11).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pzc.analysis.sensing_solve import Resolver

from .kalman import predict, schedule_covariances
from .model import StochasticPlant
from .onoff import OnOffMonteCarlo

GRID = 20001  # points on the measurement axis before refinement


@dataclass(frozen=True)
class UpdateTable:
    """Distinct update sequences, most likely first."""

    measurement_step: int
    update_step: int
    sequences: np.ndarray  # (K, m) 0/1: u(T_u .. N-1)
    probability: np.ndarray  # (K,)
    lower: np.ndarray | None = None  # (K,) measurement interval per sequence (single
    upper: np.ndarray | None = None  #      measurement only; ±inf at the ends)
    exact_range: tuple[float, float] | None = None  # interval tables: the scanned, exact part

    def by_sequence(self) -> tuple[np.ndarray, np.ndarray]:
        """(distinct sequences, their probability), most likely first: one sequence can be
        optimal on several separate intervals of the measurement axis (Figs 4.9, 4.10)."""
        seqs, inverse = np.unique(self.sequences, axis=0, return_inverse=True)
        prob = np.bincount(inverse.ravel(), weights=self.probability, minlength=len(seqs))
        order = np.argsort(-prob, kind="stable")
        return seqs[order], prob[order]

    @property
    def distinct(self) -> int:
        return len(self.by_sequence()[0])

    @property
    def cumulative(self) -> np.ndarray:
        """P(the optimal update is among the k most likely stored), k = 1.. (Fig 4.11)."""
        return np.cumsum(self.by_sequence()[1])

    def stored_for(self, coverage: float) -> int:
        """How many sequences a table must store to hold the optimum with this probability."""
        return int(np.searchsorted(self.cumulative, coverage - 1e-12) + 1)


def interval_table(plant: StochasticPlant, T_l: int, T_u: int, u_nominal, span: float = 6.0) -> UpdateTable:
    """The exact partition of a single scalar measurement's axis (one sensor, one time)."""
    if plant.p != 1:
        raise ValueError("an interval table needs one measured signal; use sampled_table")
    base, slope, mean, sd = _affine_estimate(plant, T_l, T_u, u_nominal)
    solver = Resolver(plant.A, plant.B, plant.u_on, plant.W, plant.N - T_u, plant.x_d)
    y = mean + sd * np.linspace(-span, span, GRID)
    codes = _codes(solver.solve(base + np.outer(y, slope)).sequences)
    cuts = [_refine(solver, base, slope, y[i], y[i + 1]) for i in np.flatnonzero(np.diff(codes))]
    edges = np.concatenate([[-np.inf], cuts, [np.inf]])
    mids = np.concatenate([[y[0]], (edges[1:-2] + edges[2:-1]) / 2, [y[-1]]]) if cuts else y[:1]
    seqs = solver.solve(base + np.outer(mids, slope)).sequences
    from scipy.stats import norm

    prob = np.diff(norm.cdf((edges - mean) / sd))
    order = np.argsort(-prob, kind="stable")
    return UpdateTable(T_l, T_u, seqs[order], prob[order], edges[:-1][order], edges[1:][order],
                       (float(y[0]), float(y[-1])))


def sampled_table(mc: OnOffMonteCarlo) -> UpdateTable:
    """Distinct last updates of a Monte Carlo and their frequencies (any measurement set)."""
    seqs, counts = np.unique(mc.updates, axis=0, return_counts=True)
    order = np.argsort(-counts, kind="stable")
    return UpdateTable(mc.measurement_times[-1], mc.update_times[-1], seqs[order],
                       counts[order] / counts.sum())


def _affine_estimate(plant, T_l, T_u, u_nominal):
    """x̂(T_u) = base + slope·y for the measurement y at T_l, and y's mean and std."""
    u = np.asarray(u_nominal, dtype=float) * plant.u_on
    prior = predict(plant, plant.x0, u[:T_l])  # eq 4.5
    cov = schedule_covariances(plant, [T_l])
    K = cov.gains[0][0][:, 0]  # (n,): one scalar measurement
    P = cov.priors[0][0]
    s = float(np.sqrt((plant.C @ P @ plant.C.T + plant.R)[0, 0]))
    Ad = np.linalg.matrix_power(plant.A, T_u - T_l)
    drift = predict(plant, np.zeros(plant.n), u[T_l:T_u])  # eq 4.3's input sum
    c = float((plant.C @ prior)[0])
    base = Ad @ (prior - K * c) + drift  # eq 4.4 then 4.3
    return base, Ad @ K, c, s


def _codes(seqs: np.ndarray) -> np.ndarray:
    return seqs.astype(np.int64) @ (1 << np.arange(seqs.shape[1], dtype=np.int64))


def _refine(solver, base, slope, lo: float, hi: float, tol: float = 1e-12) -> float:
    """Bisection to the measurement value where the optimal sequence changes."""
    code_lo = _codes(solver.solve((base + lo * slope)[None, :]).sequences)[0]
    while hi - lo > tol * max(1.0, abs(lo)):
        mid = 0.5 * (lo + hi)
        if _codes(solver.solve((base + mid * slope)[None, :]).sequences)[0] == code_lo:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def table_json(table: UpdateTable, task: str, signal: str) -> dict:
    """Rows are intervals of the measurement (interval tables) or distinct sequences."""
    rows = []
    for i, seq in enumerate(table.sequences):
        row = {"sequence": "".join(map(str, seq.tolist())), "probability": float(table.probability[i])}
        # JSON has no infinity: an open end is null
        if table.lower is not None:
            row["measurement"] = [None if np.isinf(v) else float(v) for v in (table.lower[i], table.upper[i])]
        rows.append(row)
    return {"task": task, "measured": signal, "measurement_step": table.measurement_step,
            "update_step": table.update_step, "bits": int(table.sequences.shape[1]),
            "exact_range": list(table.exact_range) if table.exact_range else None,
            "rows_stored": len(rows), "distinct_sequences": table.distinct,
            "cumulative_probability": table.cumulative.tolist(), "rows": rows}


def c_header(table: UpdateTable, task: str, signal: str, unit: str) -> str:
    """A C header for a microcontroller: interval upper ends (sorted) and bit patterns;
    bit i of a pattern is u(T_u + i). Only for interval tables."""
    if table.lower is None:
        raise ValueError("a C lookup header needs an interval table (one scalar measurement)")
    order = np.argsort(table.upper)
    ident = "".join(ch if ch.isalnum() else "_" for ch in task).upper()
    uppers = ", ".join("INFINITY" if np.isinf(u) else f"{u:.9g}f" for u in table.upper[order])
    codes = ", ".join(f"0x{int(c):08x}u" for c in _codes(table.sequences[order]))
    K = len(order)
    return "\n".join([
        f"/* pzc update table for task '{task}' (thesis 4.4.2.4): measure {signal} [{unit}] at",
        f"   step {table.measurement_step}, apply the pattern from step {table.update_step}:",
        "   pick the first i with y < PZC_{0}_UPPER[i]; bit k of the pattern is u(step + k).".format(ident),
        f"   Exact for {table.exact_range[0]:.6g} <= y <= {table.exact_range[1]:.6g} (+-6 sd). */",
        f"#ifndef PZC_{ident}_UPDATES_H",
        f"#define PZC_{ident}_UPDATES_H",
        "#include <math.h>",
        "#include <stdint.h>",
        f"#define PZC_{ident}_MEASURE_STEP {table.measurement_step}",
        f"#define PZC_{ident}_UPDATE_STEP {table.update_step}",
        f"#define PZC_{ident}_BITS {table.sequences.shape[1]}",
        f"#define PZC_{ident}_COUNT {K}",
        f"static const float PZC_{ident}_UPPER[{K}] = {{{uppers}}};",
        f"static const uint32_t PZC_{ident}_PATTERN[{K}] = {{{codes}}};",
        f"#endif /* PZC_{ident}_UPDATES_H */",
        "",
    ])


def plot_table(table: UpdateTable, path=None, title: str = "", *, ax=None):
    """Figs 4.9-4.11: probability of each stored update and the cumulative probability
    that the optimal update is stored, against the number stored; ``ax``: the caller's
    two Axes. Saved to ``path`` when given; returns the Figure."""
    from pzc.outputs import finish_figure, panels

    _, prob = table.by_sequence()
    k = np.arange(1, len(prob) + 1)
    own = ax is None
    fig, (ax, bx) = panels(ax, 2, (10, 4), "plot_table", shape=(1, 2), sharex=False)
    ax.bar(k, prob, color="tab:blue")
    ax.set(xlabel="update sequence (most likely first)", ylabel="probability",
           title=title or f"measure at {table.measurement_step}, update at {table.update_step}")
    bx.step(k, np.cumsum(prob), where="post", color="tab:red")
    bx.set(xlabel="sequences stored", ylabel="P(optimal update stored)", ylim=(0, 1.02))
    bx.grid(True, alpha=0.3)
    return finish_figure(fig, path, own=own, dpi=120)

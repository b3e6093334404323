"""Starting solutions for the MILP back ends: a cheap legal mode sequence, found on the task.

HiGHS spends most of a loose-box solve at large N in its root heuristics hunting for an
incumbent; a direct search on the task finds one in milliseconds. What is found here is
only a start: the back end proves or improves it, so it never changes an optimum.

Circuits with fixed levels (``task.is_finite_state``, thesis Case 1): pulse trains. The
circuit rests in its initial mode β and leaves it for k pulses of one mode π,

    β…β π…π β…β π…π β…β        pulse i on the steps [t(2i), t(2i+1))

so a train is a strictly increasing tuple of 2k boundaries in 0..N. Each load's final
signals are affine in its node voltage (eq 2.7, s(N) = S A^N x0 + Σ_k Φ[:, k] u(k)), so
with the prefix sums P[:, t] = Σ_{k<t} Φ[:, k] a train's final signals are

    s = s_β + (V_π - V_β) · Σ_i (P[:, t(2i+1)] - P[:, t(2i)]),

a difference of prefix sums. One pulse: every (start, end) pair is an entry of the
difference matrix P[end] - P[start], filtered with numpy at once; trains of two or three
pulses (``max_pulses``) are evaluated as every increasing tuple of boundaries (beyond
``TRAIN_BUDGET`` trains on an evenly spaced subset of the steps). The trains inside
every final box are ranked by their cost (the step costs of the mode graph, eqs 2.5-2.6)
and the cheapest that passes the recount (guards, the charge limit, the final boxes
summed step by step) is the start. The MILP gets one-pulse starts only
(``START_MAX_PULSES``).

Circuits with a continuous state (Case 2): the circuit DP's first incumbent, one pass of
its beam search (:mod:`pzc.solvers.dp_circuit`), or the DP's own answer when the
certificate ran (the pipeline passes it in).

Returns a :class:`Found`: the sequence (or None) and what found it; the pipeline encodes
it in the IR's columns (:func:`pzc.lower.encode.encode_start`) and checks every row.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from math import comb
from typing import Optional

import numpy as np

from pzc.solvers.base import SolveOptions
from pzc.task.switched import Objective, SwitchedTask

#: trains of two or more pulses evaluated at most per pulse count (one numpy pass);
#: beyond it their boundaries come from an evenly spaced subset of the steps
TRAIN_BUDGET = 400_000
#: most pulses in a train the search can try (:func:`pulse_search`)
MAX_PULSES = 3
#: most pulses in the start handed to a MILP. A one-pulse start is optimal whenever
#: resting misses the box and one charging suffices, and HiGHS then proves it at the
#: root; a start of two or more chargings left HiGHS slower on most of the thesis 5.2
#: study's tight instances (it skips the root restart it makes when its own heuristics
#: find that incumbent: docs/performance.md, "Warm starts"), so none is handed over
START_MAX_PULSES = 1
#: cheapest candidates recounted exactly before the search gives up
VERIFY = 16
#: a candidate's final signals must lie this fraction of the box width inside the box
#: (the IR's final rows then hold after rounding)
INSIDE_MARGIN = 1e-9
#: children the circuit DP's incumbent pass may generate
INCUMBENT_MAX_EXPANDED = 2_000_000

PULSE_SEARCH = "pulse-search"
DP_INCUMBENT = "dp-incumbent"


@dataclass(frozen=True)
class Found:
    """A start's mode sequence (None: none found, ``why`` says why) and its objective."""

    modes: Optional[np.ndarray]
    source: str
    objective: Optional[float] = None
    why: str = ""
    search_s: float = 0.0


def find_start(task: SwitchedTask, options: SolveOptions = SolveOptions()) -> Found:
    """A legal sequence that meets every final box, cheap to find (see the module doc)."""
    t0 = time.perf_counter()
    if task.objective == Objective.ERROR:
        return Found(None, "", why="minimize error: the outer approximation builds its own models")
    if task.sense != "minimize" and task.objective != Objective.FINAL_NODE:
        return Found(None, "", why=f"no start search for a maximised {task.objective}")
    found = pulse_search(task) if task.is_finite_state else circuit_incumbent(task, options)
    return Found(found.modes, found.source, found.objective, found.why, time.perf_counter() - t0)


# ------------------------------------------------------------------ level circuits
@dataclass(frozen=True)
class _Boxes:
    """The final box rows of every load: signal per volt on the load's node per step."""

    D: np.ndarray  # (R, N)
    node: np.ndarray  # (R,) the node driving each row's load
    free: np.ndarray  # (R,) signals with every input at 0 V
    lo: np.ndarray
    hi: np.ndarray


def _boxes(task: SwitchedTask) -> _Boxes:
    D, node, free, lo, hi = [], [], [], [], []
    for load in task.loads:
        rows = [r for r in load.final if r.is_box]
        if not rows:
            continue
        idx = [r.signal for r in rows]
        D.append(task.input_map(load)[idx])
        free.append(task.free_response(load)[idx])
        node += [load.node] * len(rows)
        lo += [r.lo for r in rows]
        hi += [r.hi for r in rows]
    N = task.steps
    return _Boxes(np.vstack(D) if D else np.zeros((0, N)), np.array(node, int),
                  np.concatenate(free) if free else np.zeros(0), np.array(lo, float),
                  np.array(hi, float))


def _step_costs(task: SwitchedTask) -> tuple[np.ndarray, np.ndarray]:
    """(C, C0): C[a, b] the cost of a step in mode b after mode a (k >= 1, where the
    state before is b_a), C0[b] of step 0 (from c0); +inf where no edge exists."""
    M = len(task.modes)
    V = task.mode_values()
    init = task.mode_index(task.initial_mode)
    C, C0 = np.full((M, M), np.inf), np.full(M, np.inf)
    for a, b, d in task.edges():
        if task.objective == Objective.SWITCHES:
            C[a, b] = float(d["switch"])
        else:
            C[a, b] = task.step_energy(a, b, V[a])
        if a == init:
            C0[b] = float(d["switch"]) if task.objective == Objective.SWITCHES else \
                task.step_energy(a, b, task.c0)
    return C, C0


def _increasing_tuples(n: int, r: int) -> np.ndarray:
    """Every strictly increasing r-tuple of range(n), (comb(n, r), r), lexicographic:
    built column by column, each row repeated once per value that may follow it."""
    T = np.arange(max(n - r + 1, 0), dtype=np.int32)[:, None]
    for j in range(1, r):
        last = T[:, -1]
        count = np.maximum(n - r + j - last, 0)  # values last+1 .. n-r+j leave room for the rest
        row = np.repeat(np.arange(len(T)), count)
        offset = np.arange(row.size) - np.repeat(np.cumsum(count) - count, count)
        T = np.column_stack([T[row], last[row] + 1 + offset.astype(np.int32)])
    return T


def _grid(N: int, r: int) -> np.ndarray:
    """Boundary positions in 0..N for trains of r/2 pulses: all of them when the trains
    fit TRAIN_BUDGET, else the largest evenly spaced subset (0 and N kept) that does."""
    g = N + 1
    while g > r and comb(g, r) > TRAIN_BUDGET:
        g -= 1
    return np.unique(np.round(np.linspace(0, N, g)).astype(int))


def pulse_search(task: SwitchedTask, max_pulses: int = START_MAX_PULSES) -> Found:
    """The cheapest train of at most ``max_pulses`` pulses found that meets every final
    box, fewer pulses first (module doc)."""
    base = task.mode_index(task.initial_mode)
    C, C0 = _step_costs(task)
    if not np.isfinite(C[base, base]):
        return Found(None, PULSE_SEARCH, why="the initial mode cannot be held")
    boxes = _boxes(task)
    N = task.steps
    V = task.mode_values()
    P = np.concatenate([np.zeros((boxes.D.shape[0], 1)), np.cumsum(boxes.D, axis=1)], axis=1)
    s_base = boxes.free + V[base, boxes.node] * P[:, N]
    if _inside(s_base[:, None], boxes).all():
        resting = _verified(task, boxes, V, np.full(N, base, dtype=int))
        if resting is not None:
            return resting
    pulses = [m for m in range(len(task.modes)) if m != base and np.isfinite(C[base, m])]
    for k in range(1, max_pulses + 1):
        grid = np.arange(N + 1) if k == 1 else _grid(N, 2 * k)
        if grid.size < 2 * k:
            break
        found = _best_train(task, boxes, P, s_base, C, C0, base, pulses, k, grid)
        if found is not None:
            return found
    return Found(None, PULSE_SEARCH,
                 why=f"no train of at most {max_pulses} pulse(s) meets the final boxes")


def _inside(s: np.ndarray, boxes: _Boxes) -> np.ndarray:
    """(R, K) -> (K,): every row inside its box, by INSIDE_MARGIN of its width."""
    m = INSIDE_MARGIN * (boxes.hi - boxes.lo)
    return np.all((s >= (boxes.lo + m)[:, None]) & (s <= (boxes.hi - m)[:, None]), axis=0)


def _feasible_trains(boxes: _Boxes, P, s_base, step, k: int, grid: np.ndarray) -> np.ndarray:
    """Trains of k pulses with boundaries on ``grid`` whose final signals lie inside every
    box, as boundaries (K, 2k): every increasing tuple of grid points."""
    if k == 1:
        return _feasible_pulses(boxes, P, s_base, step, grid)
    trains = grid[_increasing_tuples(grid.size, 2 * k)]
    swing = (P[:, trains[:, 1::2]] - P[:, trains[:, 0::2]]).sum(axis=2)  # (R, K)
    return trains[_inside(s_base[:, None] + step[:, None] * swing, boxes)]


def _feasible_pulses(boxes: _Boxes, P, s_base, step, grid: np.ndarray) -> np.ndarray:
    """One-pulse trains (start, end) inside every box: the matrix of prefix-sum
    differences P[end] - P[start] against the row whose box is narrowest for its
    spread, the other rows only at the pairs that survive it."""
    active = np.flatnonzero(step != 0)
    margin = INSIDE_MARGIN * (boxes.hi - boxes.lo)
    lo = (boxes.lo + margin - s_base)  # the swing step·(P[end] - P[start]) must lie in [lo, hi]
    hi = (boxes.hi - margin - s_base)
    if np.any((step == 0) & ((lo > 0) | (hi < 0))):  # a row no pulse can move is missed
        return np.zeros((0, 2), int)
    if not active.size:
        a, b = np.triu_indices(grid.size, 1)
        return np.column_stack([grid[a], grid[b]])
    spread = np.ptp(P[active][:, grid], axis=1) * np.abs(step[active])
    first = active[np.argmin((hi[active] - lo[active]) / np.maximum(spread, 1e-300))]
    Pg = P[first, grid] * step[first]
    d = Pg[None, :] - Pg[:, None]  # [start, end]
    a, b = np.nonzero((d >= lo[first]) & (d <= hi[first]))
    keep = a < b
    a, b = grid[a[keep]], grid[b[keep]]
    swing = step[:, None] * (P[:, b] - P[:, a])
    ok = np.all((swing >= lo[:, None]) & (swing <= hi[:, None]), axis=0)
    return np.column_stack([a[ok], b[ok]])


def _best_train(task, boxes, P, s_base, C, C0, base, pulses, k, grid) -> Optional[Found]:
    """The cheapest feasible train of k pulses over every pulse mode, recounted."""
    N, V = task.steps, task.mode_values()
    costs, modes, kept = [], [], []
    for m in pulses:
        step = V[m, boxes.node] - V[base, boxes.node]  # (R,) volts the pulse adds
        trains = _feasible_trains(boxes, P, s_base, step, k, grid)
        starts, ends = trains[:, 0::2], trains[:, 1::2]
        lengths, n_after = ends - starts, (ends < N).sum(axis=1)
        keep = _legal_shape(C, base, m, lengths, n_after)
        trains, starts, lengths, n_after = trains[keep], starts[keep], lengths[keep], n_after[keep]
        costs.append(_train_cost(C, C0, base, m, starts, lengths, n_after, N - lengths.sum(axis=1)))
        modes.append(np.full(len(trains), m))
        kept.append(trains)
    if not costs:
        return None
    cost, modes, kept = np.concatenate(costs), np.concatenate(modes), np.concatenate(kept)
    for i in np.argsort(cost, kind="stable")[:VERIFY]:
        seq = np.full(N, base, dtype=int)
        for a, b in zip(kept[i, 0::2], kept[i, 1::2]):
            seq[a:b] = modes[i]
        verified = _verified(task, boxes, V, seq)
        if verified is not None:
            return verified
    return None


def _legal_shape(C, base, m, lengths, n_after) -> np.ndarray:
    """Trains whose every step follows an edge of the mode graph (guards come later)."""
    ok = np.ones(len(lengths), bool)
    if not np.isfinite(C[m, m]):
        ok &= (lengths <= 1).all(axis=1)
    if not np.isfinite(C[m, base]):
        ok &= n_after == 0
    return ok


def _train_cost(C, C0, base, m, starts, lengths, n_after, base_steps) -> np.ndarray:
    """Step costs of each train: base steps at C[β, β] (C0[β] at step 0, C[π, β] after a
    pulse), each pulse entered at C[β, π] (C0[π] at step 0) and held at C[π, π]."""
    def finite(v):
        return v if np.isfinite(v) else 0.0  # an edge a train does not take

    first = starts[:, 0] == 0
    enter = np.where(starts == 0, C0[m], C[base, m]).sum(axis=1)
    hold = (lengths - 1).sum(axis=1) * finite(C[m, m])
    after = n_after * finite(C[m, base])
    rest = (base_steps - n_after) * C[base, base] + np.where(first, 0.0, C0[base] - C[base, base])
    return enter + hold + after + rest


def _verified(task: SwitchedTask, boxes: _Boxes, V: np.ndarray, seq: np.ndarray) -> Optional[Found]:
    """The sequence as a Found when it is legal on the guards (trains follow the mode
    graph by construction; the IR check of the encoded start sees every row), within
    the charge limit and inside every final box (signals summed step by step, eq 2.7, not
    from the prefix sums)."""
    guarded = any(mode.G.size for mode in task.modes)  # trains follow the graph's edges
    if guarded and not task.legal(seq):
        return None
    if task.charge_limit is not None and task.sequence_cost(seq)["charges"] > task.charge_limit:
        return None
    signals = boxes.free + np.einsum("rk,rk->r", boxes.D, V[seq][:, boxes.node].T)
    if not _inside(signals[:, None], boxes).all():
        return None
    return Found(seq, PULSE_SEARCH, task.objective_value(seq))


# ------------------------------------------------------------------ circuits (Case 2)
def circuit_incumbent(task: SwitchedTask, options: SolveOptions) -> Found:
    """The circuit DP's first incumbent: one pass of its beam search ranked by the
    objective bound, then, when that finds nothing, its beams ranked by the feasibility
    margin alone (:func:`pzc.solvers.dp_circuit.solve_circuit` runs the same passes
    first and proves or improves their answer), within INCUMBENT_MAX_EXPANDED children."""
    from pzc.solvers import dp_circuit

    if not dp_circuit.accepts(task):
        return Found(None, DP_INCUMBENT, why=f"the circuit DP does not take objective {task.objective}")
    search = dp_circuit._Search(task, options, dp_circuit.DEFAULT_MAX_STATES,
                                INCUMBENT_MAX_EXPANDED, time.perf_counter())
    passes = [(dp_circuit.BEAM_WIDTHS[0], False)] + [(w, True) for w in dp_circuit.FEASIBILITY_BEAM_WIDTHS]
    try:
        for width, feasible_only in passes:
            _, seq = search.run(None, beam=width, feasible_only=feasible_only)
            if seq is not None:
                seq = np.asarray(seq, dtype=int)
                return Found(seq, DP_INCUMBENT, task.objective_value(seq))
    except dp_circuit._Refused as exc:
        return Found(None, DP_INCUMBENT, why=f"the DP's incumbent passes stopped: {exc}")
    return Found(None, DP_INCUMBENT, why="the DP's beam passes found no sequence inside the final boxes")

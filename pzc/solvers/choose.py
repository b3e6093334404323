"""``--backend auto``: which back end answers a task, decided from the task alone.

The exact structured search (the back end declaring ``exact`` and ``task``: meet in the
middle over the legal level sequences, or the circuit DP) answers when its predicted
work is small; a MILP (the first available back end declaring ``exact`` and ``integer``
and not ``task``) answers otherwise, or when the exact search refuses or stops at its
budget. Back ends are found by their declared capabilities (:func:`pzc.solvers.names_with`),
never by name.

The prediction is a count, never a clock, so the same task gets the same back end on
every machine and under any load:

* level circuits (``SwitchedTask.is_finite_state``) with a per-step objective: the
  number of legal paths in the larger half of the meet-in-the-middle split (exact, by
  powers of the mode graph's adjacency, :func:`half_paths`), against
  :data:`MAX_HALF_PATHS`;
* ``minimize error`` on a level circuit: the head-tail pairs of the exhaustive join
  (at most the product of the two halves' paths), against :data:`MAX_PAIRS`;
* circuits with a continuous state, or the final value of a node: the circuit DP's
  children, bounded by the legal paths of every length capped at its live-state limit
  (:func:`circuit_children`). The circuit DP is run within the certificate's budget of
  expanded states (handed down by the pipeline) whatever the bound says: a MILP back
  end runs the same search first as its certificate (:mod:`pzc.certify`), so trying it
  first costs nothing extra when it stops, and saves the MILP's cross-check when it
  proves the optimum.

The constants below are calibrated by ``benchmarks/auto_choice.py``, which solves a grid
of tasks with both the exact search and the MILP and prints the fitted per-path cost,
the MILP's cost and the crossover; the measurement and the values are in
docs/performance.md ("Automatic choice").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional

if TYPE_CHECKING:  # the CLI's parser imports AUTO: no task types (numpy, networkx) for --help
    from pzc.task.switched import SwitchedTask

#: the name the user writes (`--backend auto`, ``pzc.compile(backend="auto")``)
AUTO = "auto"


def choices(*capabilities: str, without: tuple = ()) -> list[str]:
    """What a ``--backend`` accepts: ``auto`` (:func:`choose` picks from the task) and the
    back ends declaring ``capabilities`` and none of ``without`` (:func:`pzc.solvers.names_with`)."""
    from pzc.solvers import names_with

    return [AUTO, *names_with(*capabilities, without=without)]

# --- calibrated by benchmarks/auto_choice.py (docs/performance.md, "Automatic choice")
#: meet in the middle answers a per-step objective when its larger half holds at most
#: this many legal paths: the crossover of the fitted solve times on the on-off grid
#: (8.5e4-9.3e4 = 2^16.4-2^16.5 in two runs), rounded down to a power of two
MAX_HALF_PATHS = 2**16
#: ... and ``minimize error`` when the exhaustive join has at most this many pairs: the
#: exact search's own budget (pzc.solvers.dp_finite.DEFAULT_MAX_PAIRS), as HiGHS's outer
#: approximation was slower on every instance of the grid (no crossover: 6-72x at
#: 2^8-2^24 pairs)
MAX_PAIRS = 2**26
#: counts saturate here (a path count of 2^N for N = 1280 is never needed exactly)
_CAP = 2**80


@dataclass(frozen=True)
class Work:
    """The predicted work of the exact search: ``amount`` of ``unit`` against ``limit``."""

    amount: int
    unit: str  # "half paths", "pairs", "DP children (bound)"
    limit: int

    @property
    def small(self) -> bool:
        return self.amount <= self.limit

    def __str__(self) -> str:
        return f"{_num(self.amount)} {self.unit} {'<=' if self.small else '>'} {_num(self.limit)}"


@dataclass(frozen=True)
class Choice:
    """What auto runs first, why, and what answers if it refuses (None: nothing)."""

    backend: str
    reason: str
    fallback: Optional[str] = None
    #: the circuit DP runs within the certificate's budget and hands a stop to the MILP
    exact_first: bool = False


def choose(task: "SwitchedTask", has_milp: bool, dp_budget: int, solver: Optional[str] = None,
           certify: bool = True) -> Choice:
    """The back end for ``task``. ``has_milp``: the task was lowered to an IR, so a MILP
    can express it; ``dp_budget``: the expanded states the circuit DP may use first (the
    certificate's, pzc.certify.CERTIFICATE_MAX_EXPANDED, handed down by the pipeline);
    ``solver``: the user's --solver, which only a MILP back end takes; ``certify``
    False (--no-certify): no circuit DP before a MILP."""
    exact, milp = exact_backend(), milp_backend(task) if has_milp else None
    if not has_milp:
        return Choice(exact, "auto: no MILP can express this task; the exact search answers")
    if milp is None:
        return Choice(exact, "auto: no MILP back end is installed; the exact search answers")
    if solver is not None or exact is None:
        why = f"--solver {solver} is a MILP solver" if solver is not None else "no exact search installed"
        return Choice(milp, f"auto: {why}")
    work = predicted_work(task, dp_budget)
    if uses_circuit_dp(task) and not certify:
        return Choice(milp, "auto: --no-certify: the MILP alone, without the circuit DP")
    if uses_circuit_dp(task):
        return Choice(exact, f"auto: circuit DP first, within {_num(dp_budget)} "
                      f"expanded states (predicted {work}; a MILP runs the same search first "
                      "as its certificate)", milp, exact_first=True)
    if work.small:
        return Choice(exact, f"auto: predicted {work}", milp)
    return Choice(milp, f"auto: predicted {work} for the exact search")


def exact_backend() -> Optional[str]:
    """The first available back end that works on the task and proves its answers."""
    return _first_available(("exact", "task"), ())


def milp_backend(task: "SwitchedTask") -> Optional[str]:
    """The first available back end that proves answers over the IR (with a quadratic
    objective where the task has one)."""
    need = ("exact", "integer") + (("quadratic",) if task.objective == "error" else ())
    return _first_available(need, ("task",))


def _first_available(capabilities: tuple, without: tuple) -> Optional[str]:
    from pzc.solvers import get_backend, names_with

    return next((n for n in names_with(*capabilities, without=without) if get_backend(n).available()),
                None)


def uses_circuit_dp(task: "SwitchedTask") -> bool:
    """Does the exact search take the circuit DP (else meet in the middle)? The same
    predicate as the ``enumerate`` back end's dispatch (pzc.solvers.dp_finite.accepts)."""
    return not (task.is_finite_state and task.objective != "final")


# ------------------------------------------------------------------ the prediction
def predicted_work(task: "SwitchedTask", dp_budget: int) -> Work:
    """The exact search's work on ``task`` as a count (module docstring); the circuit
    DP's bound is compared with ``dp_budget`` expanded states."""
    if uses_circuit_dp(task):
        return Work(circuit_children(task), "DP children (bound)", dp_budget)
    n1, n2 = half_paths(task)
    if task.objective == "error":
        return Work(min(n1 * n2, _CAP), "head-tail pairs", MAX_PAIRS)
    return Work(max(n1, n2), "paths in the larger half", MAX_HALF_PATHS)


def adjacency(task: "SwitchedTask", guards: bool) -> list[list[Optional[int]]]:
    """(M+1)x(M+1): None where b may not follow a, else the closings of the supply on
    the edge a -> b (eq 3.21), with a virtual start M (the initial mode at c0), as the
    meet-in-the-middle search builds it. ``guards``: test each guard at the state the
    source mode leaves (exact with A_m = 0; False gives the graph alone, an upper bound
    for a continuous state)."""
    M = len(task.modes)
    values = task.mode_values() if guards else None
    init = task.mode_index(task.initial_mode)
    adj: list[list[Optional[int]]] = [[None] * (M + 1) for _ in range(M + 1)]
    for a, b, d in task.edges():
        sources = [(a, None if values is None else values[a])]
        if a == init:
            sources.append((M, task.c0))
        for src, c_prev in sources:
            if c_prev is None or task.modes[b].allows(c_prev):
                adj[src][b] = int(d["charges"])
    return adj


def _counts(adj: list, steps: int, limit: Optional[int], forward: bool) -> list:
    """Path counts per length t = 0..steps as [mode][closings used] lists (one column
    without a charge limit, else closings 0..limit): forward, the paths of t
    transitions from the start ending in each mode; backward, the paths of t
    transitions starting in each mode."""
    L, C = len(adj), 1 if limit is None else limit + 1
    edges = [(a, b, 0 if limit is None else ch) for a in range(L) for b in range(L)
             if (ch := adj[a][b]) is not None]
    first = [[int(forward and j == L - 1 or not forward and c == 0) for c in range(C)]
             for j in range(L)]
    out = [first]
    for _ in range(steps):
        prev, nxt = out[-1], [[0] * C for _ in range(L)]
        for a, b, ch in edges:
            src, dst = (a, b) if forward else (b, a)
            for c in range(C - ch):
                nxt[dst][c + ch] = min(nxt[dst][c + ch] + prev[src][c], _CAP)
        out.append(nxt)
    return out


def half_paths(task: "SwitchedTask") -> tuple[int, int]:
    """(heads, tails) the meet-in-the-middle search enumerates: the legal paths of steps
    0..h-1 and the tails from every mode reachable at step h, each within the charge
    limit, at the split h that pzc.solvers.dp_finite chooses (the one minimising (max,
    sum) of the two counts without the limit). O(N·M²) instead of a matrix power per
    split; without a charge limit the counts equal the search's ``info["paths"]``."""
    N = int(task.steps)
    if N == 0:
        return 1, 1
    adj = adjacency(task, guards=True)
    f, g = _counts(adj, N, None, True), _counts(adj, N, None, False)
    best = None
    for h in range(N):
        n1 = sum(row[0] for row in f[h])
        n2 = min(sum(g[N - h - 1][r][0] for r, row in enumerate(f[h + 1]) if row[0]), _CAP)
        key = (max(n1, n2), n1 + n2)
        if best is None or key < best[0]:
            best = (key, h, n1, n2)
    _, h, n1, n2 = best
    if task.charge_limit is None:
        return n1, n2
    fl, gl = _counts(adj, h, task.charge_limit, True), _counts(adj, N - h - 1, task.charge_limit, False)
    heads = min(sum(map(sum, fl[h])), _CAP)
    tails = min(sum(sum(gl[N - h - 1][r]) for r, row in enumerate(f[h + 1]) if row[0]), _CAP)
    return heads, tails


def circuit_children(task: "SwitchedTask") -> int:
    """An upper bound on the children the circuit DP generates: per step, the legal
    paths of that length (the mode graph, guards ignored) or the live-state limit times
    the largest out-degree, whichever is smaller (merging and pruning only lower it)."""
    from pzc.solvers.dp_circuit import DEFAULT_MAX_STATES

    N = int(task.steps)
    adj = adjacency(task, guards=False)
    degree = max((sum(ch is not None for ch in row) for row in adj), default=0)
    f = _counts(adj, N, None, True)
    per_step = (sum(row[0] for row in f[k]) for k in range(1, N + 1))
    return min(sum(min(n, DEFAULT_MAX_STATES * degree) for n in per_step), _CAP)


def _num(n: int) -> str:
    return f"{n:,}" if n < 10**6 else f"{float(n):.2g}"

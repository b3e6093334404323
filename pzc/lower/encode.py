"""The forward direction of the lowering: a task-level mode sequence as a point of the IR.

:meth:`pzc.lower.chain.Lowered.invert` maps a solver's values of the IR's columns back
to a mode sequence; :func:`encode` goes the other way. Given a legal sequence it fills
every column the chain created with the value that sequence implies, solving each
pass's rows for its auxiliary columns:

    z[k, l] / w[k, m]   one-hot of the mode at step k (eq 3.18)
    e[k, j] / f[k, j]   1 when edge j = (a, b) is taken into step k (a the mode at k-1,
                        the initial mode at k = 0)
    x[k-1]              the plant state at step k, x(k) = A x(k-1) + B u(k-1) (eq 2.3)
    c[k, i]             the circuit state, c(k) = A_m c(k-1) + b_m (eqs 3.16-3.17)
    p[k-1, m, i]        w[k, m]·c_i(k-1) (eq 3.19)
    closing[k]          1 when step k closes the supply switch (eq 3.21)
    s[k, m]             w[k-1, m]·w[k, m] (the switches objective's stays)

and divides by the scaling pass's column factors. A block without a rule here is an
error (:class:`NoForwardRule`), never a zero: a pass that adds columns adds its rule.

:func:`encode_start` is what the pipeline hands a back end: the encoded vector as an
:class:`pzc.ir.Start`, only after checking that it satisfies every row and bound of the
IR within ``START_TOLERANCE``; a start that fails is dropped with the reason.
"""
from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from pzc.ir import Block, Start, VarKind
from pzc.lower.chain import Lowered

#: largest row or bound violation of an encoded start, in the scaled IR's units (every
#: row's largest coefficient is 1 there): HiGHS's primal feasibility tolerance
START_TOLERANCE = 1e-7


class NoForwardRule(ValueError):
    """The IR has a column block :func:`encode` has no rule for."""


def encode(lowered: Lowered, modes) -> np.ndarray:
    """Values of every column of ``lowered.ir`` (scaled) for the mode sequence ``modes``."""
    task = lowered.task
    seq = np.asarray(modes, dtype=int).reshape(-1)
    if seq.size != task.steps:
        raise ValueError(f"a sequence of {seq.size} modes for a task of {task.steps} steps")
    ir = lowered.ir
    x = np.zeros(ir.n_vars)
    filled = np.zeros(ir.n_vars, dtype=bool)
    for block in ir.var_blocks:
        rule = _rule(lowered, block)
        if rule is None:
            raise NoForwardRule(f"no forward rule for the column block {block.name!r} "
                                f"(added by pass {block.origin!r})")
        x[block.slice] = np.asarray(rule(lowered, seq), float).reshape(-1)
        filled[block.slice] = True
    if not filled.all():
        raise NoForwardRule("columns outside every block")
    scaling = ir.scaling
    return x if scaling is None else x / scaling.col_scale


def encode_start(lowered: Lowered, modes, source: str,
                 objective_physical: Optional[float] = None) -> tuple[Optional[Start], str]:
    """(the start, "") when the encoded sequence satisfies every row, bound and
    integrality of the IR within START_TOLERANCE, else (None, why it was dropped)."""
    try:
        x = encode(lowered, modes)
    except (NoForwardRule, ValueError) as exc:
        return None, str(exc)
    ir = lowered.ir
    violation = ir.max_violation(x)
    if not violation <= START_TOLERANCE:
        return None, (f"the encoded start violates a row or bound of the IR by {violation:.3g} "
                      f"(tolerance {START_TOLERANCE:g})")
    integral = np.asarray(ir.kinds) != VarKind.CONTINUOUS
    if integral.any() and np.max(np.abs(x[integral] - np.round(x[integral]))) > START_TOLERANCE:
        return None, "the encoded start has a fractional value in an integer column"
    return Start(x, source, ir.objective_value(x), objective_physical), ""


# ----------------------------------------------------------------- rules per block
def _previous(task, seq: np.ndarray) -> np.ndarray:
    """The mode before each step: the initial mode, then the sequence shifted by one."""
    return np.concatenate([[task.mode_index(task.initial_mode)], seq[:-1]]).astype(int)


def _one_hot(lowered: Lowered, seq: np.ndarray) -> np.ndarray:
    M = len(lowered.task.modes)
    return np.eye(M)[seq]


def _edge_indicators(lowered: Lowered, seq: np.ndarray) -> np.ndarray:
    edges = lowered.layout.edges
    src = np.array([a for a, _, _ in edges], dtype=int)
    dst = np.array([b for _, b, _ in edges], dtype=int)
    prev = _previous(lowered.task, seq)
    return ((prev[:, None] == src[None, :]) & (seq[:, None] == dst[None, :])).astype(float)


def _plant_states(lowered: Lowered, seq: np.ndarray) -> np.ndarray:
    """x[k-1] = the actuator's state after k inputs, u(k) = b of the mode at k."""
    task = lowered.task
    (load,) = task.actuators
    A, B = load.plant.A, load.plant.B
    u = task.mode_values()[seq, load.node]
    x, out = load.x0.astype(float), []
    for uk in u:
        x = A @ x + B * uk
        out.append(x)
    return np.array(out)


def _circuit_state(lowered: Lowered, seq: np.ndarray) -> np.ndarray:
    return lowered.task.run(seq)


def _products(lowered: Lowered, seq: np.ndarray) -> np.ndarray:
    w = _one_hot(lowered, seq)
    c = lowered.task.run(seq)
    return w[1:, :, None] * c[:-1, None, :]


def _closings(lowered: Lowered, seq: np.ndarray) -> np.ndarray:
    task = lowered.task
    charge = np.array([task.is_charge(m) for m in range(len(task.modes))], dtype=float)
    return np.maximum(charge[seq] - charge[_previous(task, seq)], 0.0)


def _stays(lowered: Lowered, seq: np.ndarray) -> np.ndarray:
    w = _one_hot(lowered, seq)
    before = _one_hot(lowered, _previous(lowered.task, seq))
    return w * before


Rule = Callable[[Lowered, np.ndarray], np.ndarray]

#: blocks named by a layout fact: fact -> rule
_BY_FACT: dict[str, Rule] = {
    "indicators": _one_hot,
    "edge_block": _edge_indicators,
    "plant_states": _plant_states,
    "circuit_state": _circuit_state,
    "products": _products,
}
#: blocks no layout fact names: (creating pass, block name) -> rule
_BY_ORIGIN: dict[tuple[str, str], Rule] = {
    ("charge-limit", "closing"): _closings,
    ("mode-charge-limit", "closing"): _closings,
    ("switches-objective", "s"): _stays,
    ("mode-switches-objective", "s"): _stays,
}


def _rule(lowered: Lowered, block: Block) -> Optional[Rule]:
    for fact, rule in _BY_FACT.items():
        named = getattr(lowered.layout, fact)
        if isinstance(named, Block) and named.name == block.name and named.start == block.start:
            return rule
    return _BY_ORIGIN.get((block.origin, block.name))

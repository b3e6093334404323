"""The naive receding horizon: rebuild the remaining problem from text at every step.

The reference against which :mod:`pzc.analysis.receding` is checked (same decisions)
and measured (``benchmarks/receding_reuse.py``): at step k the task's text is edited to
``steps N-k``, ``start`` at the measured signals, ``limit charges`` less the chargings
already used, and the circuit's ``initial`` level set to the current level; the result
is parsed, checked, discretised, lowered and solved like any spec.
"""
from __future__ import annotations

import time
from typing import Optional, Sequence

import numpy as np

from pzc.analysis.simulate import sequence_cost
from pzc.solvers import SolveOptions, get_backend
from pzc.diagnostics import Span
from pzc.grammar.parser import parse


def _offset(lines: list[str], line: int, column: int) -> int:
    return sum(len(s) for s in lines[:line - 1]) + column - 1


def _line_range(lines: list[str], span: Span) -> tuple[int, int]:
    """Offsets of the whole lines a field occupies (its line ending included)."""
    start = _offset(lines, span.line, 1)
    end = _offset(lines, span.end_line, 1) + len(lines[span.end_line - 1])
    return start, end


def remaining_source(source: str, file: str, task_name: str, circuit_name: str, steps: int,
                     start: dict, units: dict, level: str, charges_left: Optional[int]) -> str:
    """The spec text of the remaining problem (see the module docstring)."""
    tree = parse(source, file)
    lines = source.splitlines(keepends=True)
    edits: list[tuple[int, int, str]] = []  # (start, end, replacement)
    for block in tree.blocks:
        if block.kind == "task" and block.name.text == task_name:
            drop, add = ("horizon", "steps", "start", "limit"), [f"    steps {steps}"]
            items = ", ".join(f"{name} {value!r} {units[name]}" for name, value in start.items())
            add.append(f"    start {items}")
            if charges_left is not None:
                add.append(f"    limit charges {charges_left}")
        elif block.kind == "circuit" and block.name.text == circuit_name:
            drop, add = ("initial",), [f"    initial {level}"]
        else:
            continue
        for f in block.fields:
            if f.key in drop:
                a, b = _line_range(lines, f.span)
                edits.append((a, b, ""))
        close = _offset(lines, block.span.end_line, block.span.end_column) - 1  # the '}'
        edits.append((close, close, "\n" + "\n".join(add) + "\n"))
    out = source
    for a, b, text in sorted(edits, key=lambda e: (e[0], e[1]), reverse=True):
        out = out[:a] + text + out[b:]
    return out


class TextStepSolver:
    """Same interface as :class:`pzc.analysis.receding.StepSolver`, but every re-solve
    edits, parses and compiles the remaining problem from text."""

    def __init__(self, compiled, backend: str = "highs", options: SolveOptions = SolveOptions()):
        from pzc.analysis.receding import IR_BACKENDS, receding_model

        if backend not in IR_BACKENDS:
            raise ValueError(f"receding horizon re-solves need one of {', '.join(IR_BACKENDS)}")
        self.compiled, self.backend, self.options = compiled, backend, options
        self.be = get_backend(backend)
        self.rm = receding_model(compiled)  # the nominal task (for the loop's bookkeeping)
        S = self.rm.task.plant.S
        if S.shape[0] != S.shape[1]:
            raise ValueError("rebuilding from text needs signals that determine the state "
                             "(a transfer function without zeros)")

    def solve(self, past: Sequence[int], shift: np.ndarray, x_meas: np.ndarray):
        import pzc.pipeline as api
        from pzc.analysis.receding import StepSolver

        t0 = time.perf_counter()
        task, spec = self.rm.task, self.compiled.spec
        k = len(past)
        level = task.levels[int(past[-1])] if past else task.initial_level
        left = None
        if task.charge_limit is not None:
            used = sequence_cost(task, np.asarray(past, int)).charges if past else 0
            left = task.charge_limit - used
        s = task.plant.S @ x_meas
        names, units = task.plant.signal_names, task.plant.signal_units
        text = remaining_source(spec.source, spec.file, task.name, task.circuit, task.steps - k,
                                {n: float(v) for n, v in zip(names, s)},
                                dict(zip(names, units)), level, left)
        compiled = api.build(api.loads(text, spec.file), task.name, self.compiled.options)
        sol, levels = api.solve(compiled, self.backend, self.options)
        prefix = np.asarray(past, dtype=int)
        if sol.status.has_solution and levels is not None:
            return (np.concatenate([prefix, levels]), sol.status.value, False, sol.objective, "",
                    time.perf_counter() - t0)
        reason = sol.message or f"re-optimisation {sol.status.value}"
        rest, _ = StepSolver(compiled, self.backend, self.options).fallback([], np.zeros(len(task.final)))
        return (np.concatenate([prefix, rest]), "fallback", True, None, reason,
                time.perf_counter() - t0)

"""The naive receding horizon: rebuild the remaining problem from text at every step.

The reference against which the re-solvers are checked (same decisions) and measured
(``benchmarks/receding_reuse.py``): at step k the task's text is edited to
``steps N-k``, ``start`` at the measured mechanical signals (and, on a circuit with a
state, the node voltages c(k-1)), ``limit charges`` less the chargings already used,
and the circuit's ``initial`` level or mode set to the one applied last; the result is
parsed, checked, discretised and lowered like any spec and solved at its step 0 by a
fresh step solver of the same kind as the reused one.
"""
from __future__ import annotations

import time
from typing import Optional, Sequence

import numpy as np

from pzc.analysis.receding.loop import mechanics, step_solver
from pzc.diagnostics import Span
from pzc.grammar.parser import parse
from pzc.solvers import SolveOptions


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
    """The step solver :func:`step_solver` picks for ``backend`` (same interface), but
    every re-solve edits, parses and compiles the remaining problem from text."""

    def __init__(self, compiled, backend: Optional[str] = None, options: SolveOptions = SolveOptions()):
        self.inner = step_solver(compiled, backend, options)  # refuses what the loop refuses
        self.compiled, self.chosen, self.options = compiled, backend, options
        self.backend = self.inner.backend
        self.resolved_on, self.resolver = self.inner.resolved_on, self.inner.resolver
        self.task = compiled.switched
        self.mech = mechanics(self.task)
        S = self.mech.S
        if S.shape[0] != S.shape[1] or len(self.task.actuators) != 1:
            raise ValueError("rebuilding from text needs one actuator whose signals "
                             "determine its state (a transfer function without zeros)")

    def remaining(self, past: Sequence[int], c_prev: np.ndarray, x_meas: np.ndarray):
        """The Compiled remaining problem at step len(past), from edited text."""
        import pzc.pipeline as api

        task, spec = self.task, self.compiled.spec
        k = len(past)
        mode = task.mode_names[int(past[-1])] if k else task.initial_mode
        left = None
        if task.charge_limit is not None:
            left = task.charge_limit - (task.sequence_cost(past)["charges"] if k else 0)
        names, units, values = self.mech.signal_names, self.mech.signal_units, self.mech.S @ x_meas
        if not task.is_finite_state:  # the circuit state is a start value too
            names, units = names + task.node_names, units + ("V",) * task.n_nodes
            values = np.concatenate([values, c_prev if k else task.c0])
        text = remaining_source(spec.source, spec.file, task.name, task.circuit, task.steps - k,
                                {n: float(v) for n, v in zip(names, values)},
                                dict(zip(names, units)), mode, left)
        return api.build(api.loads(text, spec.file), task.name, self.compiled.options)

    def solve(self, past: Sequence[int], c_prev: np.ndarray, x_meas: np.ndarray,
              plan: Optional[np.ndarray]):
        """(modes, status, fallback, objective, reason, solve_s) at step len(past): the
        rebuilt task solved at its step 0, behind the applied past; the objective is
        recounted on the whole nominal task."""
        t0, k = time.perf_counter(), len(past)
        rebuilt = self.remaining(past, c_prev, x_meas)
        fresh = step_solver(rebuilt, self.chosen, self.options)
        rest = rebuilt.switched
        tail_plan = None if plan is None else np.asarray(plan[k:], int)
        tail, status, fb, obj, reason, _ = fresh.solve([], rest.c0, mechanics(rest).x0, tail_plan)
        full = np.concatenate([np.asarray(past, int), np.asarray(tail, int)])
        if obj is not None:
            obj = self.task.objective_value(full)
        return full, status, fb, obj, reason, time.perf_counter() - t0

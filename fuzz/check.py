"""What the harness runs on one input, in-process, and how it classifies the outcome.

Per input: ``pzc.pipeline.load`` (the API's contract: only :class:`~pzc.diagnostics.PzcError`
escapes, and every diagnostic points into the file), ``pzc check`` through the CLI (exit
0/1/2 only; 3 is the last-resort guard and a failure), and for an input that checks clean
``pzc.pipeline.build`` of its tasks (the compile path up to the model) and, for a seeded share
of inputs, a full ``pzc compile`` of one task under a small time limit, plus ``pzc power``,
``pzc gait`` and ``pzc schedule`` where the file has those blocks. Hangs, memory blow-ups
and interpreter crashes are caught one level up, by the runner's worker processes.
"""
from __future__ import annotations

import contextlib
import io
import random
import re
import traceback
from dataclasses import dataclass, field
from pathlib import Path

# Failure classes first; the runner prints them in this order.
FAILURES = ("traceback", "guard", "unpositioned", "hang", "memory", "segfault")
CLASSES = ("ok", "exit-1", "exit-2") + FAILURES


@dataclass
class Outcome:
    klass: str  # one of CLASSES: the worst thing any command did on this input
    detail: str = ""  # what went wrong (the exception, the command, the diagnostic)
    commands: list = field(default_factory=list)  # (command line, exit code) as run

    @property
    def failed(self) -> bool:
        return self.klass in FAILURES


@dataclass
class Budget:
    """How much of the compile path to run per input (deterministic shares, not clocks)."""

    tasks: int = 3  # tasks per input taken through pzc.pipeline.build
    solve_share: float = 0.25  # share of clean inputs that also get a full `pzc compile`
    time_limit: float = 5.0  # --time-limit of that compile: only a safety net
    seed: int = 0


def source_lines(data: bytes) -> list[str]:
    """The file's lines as pzc documents them (a BOM dropped; line ends \\n, \\r\\n, \\r)."""
    from pzc.grammar.source import normalise

    return normalise(data.decode("utf-8", errors="replace")).split("\n")


def position_problem(diag, path: str, lines: list[str]) -> str:
    """Why a diagnostic's position does not point at text of the file ('' when it does)."""
    span = diag.span
    if span.file != path:
        return f"[{diag.code}] {diag.message!r}: no position in the file (file {span.file!r})"
    if not 1 <= span.line <= len(lines):
        return f"[{diag.code}] {diag.message!r}: line {span.line} outside 1..{len(lines)}"
    line = lines[span.line - 1]
    if not 1 <= span.column <= len(line) + 1:
        return f"[{diag.code}] {diag.message!r}: column {span.column} outside line {span.line}"
    end = span.end_column - 1 if span.end_line == span.line else len(line)
    after_text = not line[span.column - 1:].strip(" \t") and line[:span.column - 1].strip()
    if not line[span.column - 1:end].strip(" \t") and not after_text:  # the end of a line's text
        return f"[{diag.code}] {diag.message!r}: the caret text at {span} is empty"  # is fine (EOF)
    return ""


def _exception_detail(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    where = next((f for f in reversed(frames) if "/pzc/" in f.filename), frames[-1] if frames else None)
    place = f" at {Path(where.filename).name}:{where.lineno}" if where else ""
    return f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}{place}"


def _api_call(what: str, call, path: str, lines: list[str]):
    """(value, Outcome or None): a PzcError must carry positioned diagnostics; anything
    else escaping the API is a traceback."""
    from pzc.diagnostics import PzcError

    try:
        return call(), None
    except PzcError as exc:
        for diag in exc.diagnostics:
            problem = position_problem(diag, path, lines)
            if problem:
                return None, Outcome("unpositioned", f"{what}: {problem}")
        return None, Outcome("exit-2")
    except MemoryError as exc:
        return None, Outcome("memory", f"{what}: {_exception_detail(exc)}")
    except RecursionError as exc:
        return None, Outcome("traceback", f"{what}: {_exception_detail(exc)}")
    except Exception as exc:  # noqa: BLE001 - the very thing the harness looks for
        return None, Outcome("traceback", f"{what}: {_exception_detail(exc)}")


def run_cli(argv: list[str]) -> tuple[int, str]:
    """``pzc.cli.main(argv)`` with its output captured: (exit code, stderr)."""
    from pzc.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, err.getvalue()


def _cli_outcome(argv: list[str], outcome: Outcome) -> Outcome | None:
    """Run one command (with --debug, so a guard hit comes with its traceback)."""
    code, err = run_cli(argv + ["--debug"])
    outcome.commands.append((" ".join(argv), code))
    if code in (0, 1, 2):
        return None
    lines = [ln for ln in err.splitlines() if "internal error" in ln] or err.splitlines()[-1:]
    frames = re.findall(r'File "([^"]*/pzc/[^"]*)", line (\d+)', err)
    where = f" at {Path(frames[-1][0]).name}:{frames[-1][1]}" if frames else ""
    klass = "memory" if "MemoryError" in err else "guard"
    said = " ".join(lines)[:300]
    return Outcome(klass, f"pzc {' '.join(argv)} -> exit {code}: {said}{where}", outcome.commands)


def _worst(outcome: Outcome, code: int) -> None:
    """Record a command's exit code in the input's class (failures are returned early)."""
    rank = {"ok": 0, "exit-1": 1, "exit-2": 2}
    klass = {0: "ok", 1: "exit-1"}.get(code, "exit-2")
    if rank[klass] > rank.get(outcome.klass, 0):
        outcome.klass = klass


def run_command(data: bytes, path: Path, argv: tuple) -> Outcome:
    """An argument case: the spec written to ``path``, one command on it."""
    path.write_bytes(data)
    argv = [a.format(spec=path, dir=path.parent) for a in argv]
    outcome = Outcome("ok")
    failure = _cli_outcome(argv, outcome)
    if failure:
        return failure
    _worst(outcome, outcome.commands[-1][1])
    return outcome


def run_input(data: bytes, path: Path, budget: Budget = Budget(), index: int = 0, argv: tuple = ()) -> Outcome:
    """Write ``data`` to ``path`` and run the checks; the first failure wins."""
    import pzc.pipeline as api

    if argv:
        return run_command(data, path, argv)
    path.write_bytes(data)
    file, lines = str(path), source_lines(data)
    outcome = Outcome("ok")
    spec, failure = _api_call("pzc.pipeline.load", lambda: api.load(file), file, lines)
    if failure and failure.failed:
        return failure
    failure = _cli_outcome(["check", file], outcome)
    if failure:
        return failure
    if spec is None:
        outcome.klass = "exit-2"
        return outcome
    rng = random.Random(f"pzc-fuzz-budget:{budget.seed}:{index}")
    tasks = list(spec.tasks)
    chosen = rng.sample(tasks, min(budget.tasks, len(tasks)))
    for name in chosen:
        _, failure = _api_call(f"pzc.pipeline.build(task {name})", lambda: api.build(spec, name), file, lines)
        if failure and failure.failed:
            return failure
        _worst(outcome, 2 if failure else 0)
    if rng.random() < budget.solve_share:
        for argv in _solve_commands(spec, file, chosen, budget, rng):
            failure = _cli_outcome(argv, outcome)
            if failure:
                return failure
            _worst(outcome, outcome.commands[-1][1])
    return outcome


def _solve_commands(spec, file: str, tasks: list[str], budget: Budget, rng: random.Random):
    """The commands that solve: one compile (or schedule, for a sensing task), the power and
    gait reports of the file's blocks."""
    limit = ["--time-limit", str(budget.time_limit)]
    if tasks:
        task = rng.choice(tasks)
        if spec.tasks[task].sensing is not None:
            yield ["schedule", file, "--task", task, "--json"]
        else:
            yield ["compile", file, "--task", task, "--json"] + limit
    for name in list(getattr(spec, "powers", {}))[:1]:
        yield ["power", file, "--name", name, "--json"]
    for name in list(getattr(spec, "gaits", {}))[:1]:
        yield ["gait", file, "--name", name, "--json"]

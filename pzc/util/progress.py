"""Progress of long work on stderr (rich), only when stderr is a terminal: nothing when
it is piped or captured, so logs and ``--json`` stay clean.

Two displays: :func:`progress_bar` for a known number of items (sweep points, Monte Carlo
pairs) and :func:`activity` for work of unknown length (robust rounds, a solver's search,
receding steps) as one transient line with a spinner and the elapsed time. One display
is live at a time: an activity inside another display reports through it (or stays
silent inside a bar). Both write to a private copy of the terminal's file descriptor, so
they stay visible while the solver libraries' output is captured
(:func:`pzc.solvers.quiet.solver_output_captured` sends fds 1 and 2 to the null device).
"""
from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
from typing import Callable, Iterator, Optional

#: ``on_done(done, total, row)``: one more of ``total`` items finished, with its result row
Progress = Callable[[int, int, dict], None]
#: ``say(text)``: what an activity is doing now
Say = Callable[[str], None]

_live: dict = {"say": None, "stack": None}  # the display live in this process, if any


def on_terminal() -> bool:
    """Progress is drawn only in the main process and only when stderr is a terminal."""
    try:
        return multiprocessing.parent_process() is None and sys.stderr.isatty()
    except (AttributeError, ValueError, OSError):  # a closed or replaced stream
        return False


@contextlib.contextmanager
def _terminal_console() -> Iterator[object]:
    """A rich Console on a duplicate of stderr's file descriptor (closed on exit)."""
    from rich.console import Console

    sys.stderr.flush()
    with os.fdopen(os.dup(sys.stderr.fileno()), "w", encoding="utf-8", errors="replace") as stream:
        yield Console(file=stream, force_terminal=True)


@contextlib.contextmanager
def progress_bar(enabled: bool = True, label: str = "sweep",
                 solved: Callable[[dict], bool] = lambda row: True) -> Iterator[Optional[Progress]]:
    """Yields an ``on_done(done, total, row)`` callback drawing a rich progress bar on
    stderr (None when disabled or stderr is not a terminal); rows that ``solved`` rejects
    are counted as not solved."""
    if not enabled or not on_terminal() or _live["say"] is not None:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress as Bar, TextColumn, TimeElapsedColumn

    state = {"id": None, "failed": 0}
    with _terminal_console() as console:
        bar = Bar(TextColumn(label), BarColumn(), MofNCompleteColumn(), TextColumn("{task.description}"),
                  TimeElapsedColumn(), console=console, transient=False,
                  redirect_stdout=False, redirect_stderr=False)

        def on_done(done: int, total: int, row: dict) -> None:
            if state["id"] is None:
                state["id"] = bar.add_task("", total=total)
            state["failed"] += not solved(row)
            note = f"{state['failed']} not solved" if state["failed"] else ""
            bar.update(state["id"], completed=done, description=note)

        with bar, _holding(lambda text: None):  # activities inside a bar stay silent
            yield on_done


@contextlib.contextmanager
def activity(label: str) -> Iterator[Say]:
    """Yields ``say(text)``: a transient line ``label: text`` with a spinner and the
    elapsed time while the block runs (nothing off a terminal). Inside another activity
    its words follow the outer ones on the same line (``robust design: round 2 › solving
    task sim``), and the outer line is given back on exit."""
    stack = _live["stack"]
    if stack is not None:  # inside another display
        yield from _nested(stack, label)
        return
    if _live["say"] is not None or not on_terminal():  # inside a bar, or off a terminal
        yield lambda text: None
        return
    from rich.progress import Progress as Line, SpinnerColumn, TextColumn, TimeElapsedColumn

    with _terminal_console() as console:
        line = Line(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                    console=console, transient=True, redirect_stdout=False, redirect_stderr=False)
        task = line.add_task(label, total=None)
        stack = [[label, "", lambda: line.update(task, description=_describe(stack), refresh=True)]]
        _live["stack"] = stack
        try:
            with line, _holding(lambda text: None):
                yield from _nested(stack, None)
        finally:
            _live["stack"] = None


def _nested(stack: list, label: Optional[str]) -> Iterator[Say]:
    """Push ``label`` on the live line (None: the line's own first entry), yield its
    ``say``, pop it again."""
    if label is not None:
        stack.append([label, "", stack[0][2]])
    entry = stack[-1]

    def say(text: str) -> None:
        entry[1] = text
        entry[2]()

    entry[2]()
    try:
        yield say
    finally:
        if label is not None:
            stack.remove(entry)
            entry[2]()


def _describe(stack: list) -> str:
    return " › ".join(f"{label}: {text}" if text else label for label, text, _ in stack)


@contextlib.contextmanager
def _holding(say: Say) -> Iterator[None]:
    _live["say"] = say
    try:
        yield
    finally:
        _live["say"] = None


#: ``on_step(stage, done, total)``: ``done`` of ``total`` in the named stage of one long job
Stages = Callable[[str, int, int], None]


@contextlib.contextmanager
def stage_bars(enabled: bool = True) -> Iterator[Optional[Stages]]:
    """Yields ``on_step(stage, done, total)`` drawing one rich bar per stage of a long
    job (`pzc codegen`: law, cells, reduce, check, measure) on stderr; None when disabled,
    off a terminal or inside another display. The bars start at the first step, so an
    activity the job runs before it (the schedule of a sensing task) keeps its own line;
    from then on activities inside stay silent, as inside :func:`progress_bar`."""
    if not enabled or not on_terminal() or _live["say"] is not None or _live["stack"] is not None:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress as Bar, TextColumn, TimeElapsedColumn

    with contextlib.ExitStack() as live:
        bars: list = []
        ids: dict = {}

        def on_step(stage: str, done: int, total: int) -> None:
            if not bars:
                if _live["stack"] is not None:  # an activity's line is live: it reports
                    return
                console = live.enter_context(_terminal_console())
                bars.append(live.enter_context(Bar(
                    TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    console=console, transient=False, redirect_stdout=False, redirect_stderr=False)))
                live.enter_context(_holding(lambda text: None))
            if stage not in ids:
                ids[stage] = bars[0].add_task(stage, total=total)
            bars[0].update(ids[stage], completed=done, total=total)

        yield on_step

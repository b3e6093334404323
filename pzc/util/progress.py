"""Progress of a long study on stderr (rich), so stdout stays machine-readable."""
from __future__ import annotations

import contextlib
from typing import Callable, Iterator, Optional

#: ``on_done(done, total, row)``: one more of ``total`` items finished, with its result row
Progress = Callable[[int, int, dict], None]


@contextlib.contextmanager
def progress_bar(enabled: bool = True, label: str = "sweep",
                 solved: Callable[[dict], bool] = lambda row: True) -> Iterator[Optional[Progress]]:
    """Yields an ``on_done(done, total, row)`` callback drawing a rich progress bar on
    stderr (None when disabled); rows that ``solved`` rejects are counted as not solved."""
    if not enabled:
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress as Bar, TextColumn, TimeElapsedColumn

    bar = Bar(TextColumn(label), BarColumn(), MofNCompleteColumn(), TextColumn("{task.description}"),
              TimeElapsedColumn(), console=Console(stderr=True), transient=False)
    state = {"id": None, "failed": 0}

    def on_done(done: int, total: int, row: dict) -> None:
        if state["id"] is None:
            state["id"] = bar.add_task("", total=total)
        state["failed"] += not solved(row)
        note = f"{state['failed']} not solved" if state["failed"] else ""
        bar.update(state["id"], completed=done, description=note)

    with bar:
        yield on_done

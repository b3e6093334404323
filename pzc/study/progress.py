"""Progress of a study on stderr (rich), so stdout stays machine-readable."""
from __future__ import annotations

import contextlib
from typing import Iterator, Optional

from pzc.study.run import Progress, row_ok


@contextlib.contextmanager
def progress_bar(enabled: bool = True, label: str = "sweep") -> Iterator[Optional[Progress]]:
    """Yields an ``on_done(done, total, row)`` callback drawing a rich progress bar on
    stderr (None when disabled)."""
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
        state["failed"] += not row_ok(row)
        note = f"{state['failed']} not solved" if state["failed"] else ""
        bar.update(state["id"], completed=done, description=note)

    with bar:
        yield on_done

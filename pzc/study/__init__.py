"""Parameter studies: solve one task over variations of any spec value (docs/studies.md).

    from pzc.study import sweep
    result = sweep("examples/table21.pzs",
                   ["task.strict.final.theta.tolerance=0.01rad,0.005rad,0.002rad"],
                   workers=2)
    result.rows                      # one flat dict per point
    result.write_csv("strict_sweep.csv"); result.write_plot("strict_sweep.png")

Modules: :mod:`values` (reading ``PATH=VALUES``), :mod:`paths` (finding and editing a
value in the AST), :mod:`plan` (points, each re-checked by the semantic stage),
:mod:`run` (inline or Dask execution, rows), :mod:`output` (CSV, plot, summary).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Union

from pzc.solvers import SolveOptions
from pzc.lower import LoweringOptions
from pzc.util.parallel import Interrupted
from pzc.study import output
from pzc.study.plan import Point, Study, Variation, Zip, plan
from pzc.study.run import Progress, RunConfig, execute, row_ok
from pzc.util.progress import progress_bar as _bar


@dataclass
class SweepResult:
    study: Study
    config: RunConfig
    rows: list
    elapsed_s: float

    @property
    def ok(self) -> bool:
        """Every point solved and verified by the independent simulation."""
        return all(row_ok(r) for r in self.rows)

    @property
    def solved(self) -> int:
        return sum(row_ok(r) for r in self.rows)

    def column(self, name: str):
        """One column of the rows as a float array, NaN where a point has no value
        (e.g. ``column("energy_J")``, ``column("task.strict.horizon")``)."""
        import numpy as np

        from pzc.study.run import is_missing

        return np.array([np.nan if is_missing(r.get(name)) else float(r[name]) for r in self.rows])

    def to_pandas(self):
        """The rows as a DataFrame, one row per point (columns as the CSV's). Needs pandas."""
        from pzc.util.views import pandas

        return pandas().DataFrame(self.rows, columns=output.columns(self.rows))

    def plot(self, ax=None, *, path: Optional[str] = None):
        """Objective, energy and average power against the first varied value, as a
        matplotlib Figure (``ax``: the caller's Axes, one per panel: two when the objective is
        the energy, else three; ``path``: also saved)."""
        return output.figure(self.study, self.rows, path, ax=ax)

    def __repr__(self) -> str:
        return (f"<pzc.study.SweepResult task {self.study.task!r} of {Path(self.study.file).name}: "
                f"{self.solved}/{len(self.rows)} points solved and verified in {self.elapsed_s:.1f} s>")

    def _repr_html_(self) -> str:
        from pzc.util.views import html_table

        heads, body = output.table_cells(self.study, self.rows, micro="\u00b5")
        return html_table(f"sweep of task {self.study.task} ({Path(self.study.file).name}): "
                          f"{self.solved}/{len(self.rows)} points solved and verified", body, heads)

    def write_csv(self, path: str) -> None:
        output.write_csv(self.rows, path)

    def write_plot(self, path: str) -> None:
        output.write_plot(self.study, self.rows, path)

    def summary(self, csv_path: Optional[str] = None, plot_path: Optional[str] = None) -> dict:
        return output.summary(self.study, self.rows, self.config, csv_path, plot_path, self.elapsed_s)

    def table(self) -> str:
        return output.text_table(self.study, self.rows)

    def write(self, csv_path: str, plot_path: Optional[str] = None) -> None:
        """The CSV and the plot; a second Ctrl-C must not cut the files short."""
        from pzc.util.parallel import interrupts_deferred

        with interrupts_deferred():
            self.write_csv(csv_path)
            if plot_path:
                self.write_plot(plot_path)

    def report(self, csv_path: str, plot_path: Optional[str], as_json: bool,
               interrupted: bool = False) -> str:
        """What `pzc sweep` prints: the JSON summary, or the text table with the
        :meth:`footer` under it when the sweep finished."""
        if not as_json:
            return self.table() + ("" if interrupted else "\n" + self.footer(csv_path, plot_path))
        from pzc.report.strict_json import dumps

        return dumps({**self.summary(csv_path, plot_path), "interrupted": interrupted})

    def footer(self, csv_path: str, plot_path: Optional[str]) -> str:
        """`pzc sweep`'s last line under the text table."""
        return (f"{self.solved}/{len(self.rows)} points solved and verified in {self.elapsed_s:.1f} s; "
                f"rows in {csv_path}" + (f", plot in {plot_path}" if plot_path else ""))


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`sweep`: ``result`` holds the rows of the points that had
    finished (in point order), ``total`` the number of points planned;
    :func:`sweep_to_files` sets where it wrote them (``csv_path``, ``plot_path``)."""

    def __init__(self, result: SweepResult, total: int):
        super().__init__(f"sweep interrupted: {len(result.rows)} of {total} points finished")
        self.result, self.total = result, total
        self.csv_path: Optional[str] = None
        self.plot_path: Optional[str] = None

    def report(self, as_json: bool) -> str:
        """What `pzc sweep` prints on stdout on Ctrl-C: the finished points' report (a line
        each), or nothing when none finished."""
        if not self.result.rows:
            return ""
        return self.result.report(self.csv_path, self.plot_path, as_json, interrupted=True) + "\n"

    def note(self) -> str:
        """The line `pzc sweep` prints on stderr on Ctrl-C: what finished and where it was kept."""
        finished = len(self.result.rows)
        kept = (f"their rows are in {self.csv_path}" + (f", the plot in {self.plot_path}" if self.plot_path else "")
                if finished else "nothing written")
        return f"pzc: interrupted: {finished} of {self.total} points had finished; {kept}"


def sweep(spec: Union[str, Path], variations: Sequence[str], task: Optional[str] = None, *,
          zipped: Zip = False, backend: str = "auto",
          solve_options: SolveOptions = SolveOptions(), lowering: LoweringOptions = LoweringOptions(),
          workers: Optional[int] = None, scheduler: Optional[str] = None,
          on_done: Optional[Progress] = None) -> SweepResult:
    """Plan the study (every point checked first: bad paths, units or values raise
    PzcError before anything runs), then solve every point.

    ``variations``: ``PATH=VALUES`` strings (see docs/studies.md). ``zipped``: True
    varies all (equal-length) lists together instead of the cartesian product; a list
    of path groups, e.g. ``[["task.t.final.theta.tolerance", "task.t.final.omega.tolerance"]]``,
    zips each group and takes the product across groups and the other variations. ``workers``: 1 runs
    inline, otherwise a local Dask cluster of that many processes (default: CPU
    count); ``scheduler``: address of an existing Dask scheduler. ``on_done(done,
    total, row)`` is called as points finish. Ctrl-C raises :class:`SweepInterrupted`
    with the finished points' rows.
    """
    from pzc.solvers import get_backend
    from pzc.solvers.choose import AUTO

    if backend != AUTO:  # "auto" chooses per point
        get_backend(backend)  # an unknown back end fails here, not once per point
    t0 = time.perf_counter()
    study = plan(spec, variations, task, zipped)
    config = RunConfig(study.task, backend, solve_options, lowering)
    try:
        rows = execute(study, config, workers, scheduler, on_done)
    except Interrupted as stop:
        done = [stop.finished[i] for i in sorted(stop.finished)]
        raise SweepInterrupted(SweepResult(study, config, done, time.perf_counter() - t0),
                               len(study.points)) from None
    return SweepResult(study, config, rows, time.perf_counter() - t0)


def sweep_to_files(spec: Union[str, Path], arguments: Sequence[str], task: Optional[str] = None, *,
                   out: Optional[str] = None, plot: Optional[str] = None, workers: Optional[int] = None,
                   progress: bool = True, **options) -> tuple[SweepResult, str]:
    """`pzc sweep`: :func:`sweep` (``options``: its keyword arguments) with its
    :func:`progress_bar` (on a terminal, unless ``progress`` is off), then the CSV at ``out`` (default
    ``<spec stem>_sweep.csv``, checked first) and the plot. On Ctrl-C the finished points'
    rows are written and :class:`SweepInterrupted` is raised with the paths; a PzcError
    carries the PATH=VALUES ``arguments`` as sources (its positions point into them)."""
    from pzc.diagnostics import PzcError, UsageError
    from pzc.outputs import checked_option
    from pzc.study.plan import argument_sources

    out = out or f"{'stdin' if str(spec) == '-' else Path(spec).stem}_sweep.csv"
    checked_option(out, "csv", "--out")  # the default, in the current directory
    if workers is not None and workers < 1:
        raise UsageError("--workers must be at least 1")
    try:
        with progress_bar(enabled=progress) as on_done:
            result = sweep(spec, arguments, task, workers=workers, on_done=on_done, **options)
    except PzcError as exc:
        exc.sources.update(argument_sources(arguments))
        raise
    except SweepInterrupted as stop:  # keep the finished points
        if stop.result.rows:
            stop.result.write(out, plot)
        stop.csv_path, stop.plot_path = out, plot
        raise
    result.write(out, plot)
    return result, out


__all__ = ["sweep", "sweep_to_files", "plan", "SweepResult", "SweepInterrupted", "Study", "Variation",
           "Point", "RunConfig", "progress_bar"]


def progress_bar(enabled: bool = True, label: str = "sweep"):
    """The sweep's progress bar on stderr: rows that did not solve are counted."""
    return _bar(enabled, label, solved=row_ok)

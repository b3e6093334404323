"""Running a study's points: inline, on a local Dask cluster of processes, or on an
existing Dask scheduler; one flat row per point.

Each point is one ``pzc.compile`` call. Its row holds the varied values (in SI
under the path, as written under ``PATH.given``), the result's headline numbers, the
average power over the horizon, and every numeric field the Result has (scalars, and
dicts of scalars flattened to ``name.key``), so fields added to Result later appear
in the rows without a change here. A point that fails (a back end refusing, a
compile error of that point) gives a row with status ``error`` and its message; the
study goes on.
"""
from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass
from typing import Callable, Optional

from pzc.solvers import SolveOptions
from pzc.lower import LoweringOptions
from pzc.study.plan import Point, Study

#: Result fields already in the row under another name, or not numbers.
_SKIP = {"objective", "energy_J", "charges", "switches", "checked", "status", "steps", "sample_s",
         "timings"}


@dataclass(frozen=True)
class RunConfig:
    task: str
    backend: str = "auto"
    solve_options: SolveOptions = SolveOptions()
    lowering: LoweringOptions = LoweringOptions()


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None


def result_row(result) -> dict:
    """The flat, numeric part of a Result (plus status, checked and the sequence)."""
    horizon = result.steps * result.sample_s
    energy = result.energy_J
    row = {
        "status": result.status,
        "checked": bool(result.checked),
        "objective": result.objective,
        "objective_unit": result.objective_unit,
        "energy_J": energy,
        "charges": result.charges,
        "switches": result.switches,
        "power_W": energy / horizon if energy is not None and horizon > 0 else None,
        "horizon_s": horizon,
        "steps": result.steps,
        "sample_s": result.sample_s,
    }
    for key, value in result.timings.items():
        if _number(value):
            row[key] = float(value)
    for f in dataclasses.fields(result):
        if f.name in _SKIP:
            continue
        value = getattr(result, f.name)
        if isinstance(value, bool):
            continue
        if _number(value):
            row[f.name] = value
        elif isinstance(value, dict):
            for k, v in value.items():
                if _number(v):
                    row[f"{f.name}.{k}"] = v
    row["sequence"] = " ".join(map(str, result.sequence))
    row["message"] = result.message
    return row


def run_point(point: Point, config: RunConfig) -> dict:
    """Solve one point; never raises (a failure becomes a row with status 'error')."""
    from pzc.analysis.robust_compile import compile_task  # routes robust tasks (thesis Fig 2.8)
    from pzc.solvers.quiet import fd_stdout_to_stderr
    from pzc.diagnostics import PzcError

    t0 = time.perf_counter()
    try:
        with fd_stdout_to_stderr():  # solver banners must not reach a --json stdout
            result = compile_task(point.spec, config.task, config.backend, config.solve_options,
                                  config.lowering)
        row = result_row(result)
    except PzcError as err:
        row = {"status": "error", "checked": False, "message": "; ".join(d.message for d in err.diagnostics)}
    except Exception as exc:  # a back end's own failure: recorded, the study goes on
        row = {"status": "error", "checked": False, "message": f"{type(exc).__name__}: {exc}"}
    row["run_s"] = time.perf_counter() - t0
    return row


def _row(point: Point, solved: dict) -> dict:
    row = {"point": point.index}
    for path, given, si in point.values:
        row[path] = si
        row[f"{path}.given"] = given
    row.update(solved)
    return row


Progress = Callable[[int, int, dict], None]


def execute(study: Study, config: RunConfig, workers: Optional[int] = None,
            scheduler: Optional[str] = None, on_done: Optional[Progress] = None) -> list[dict]:
    """Rows in point order. ``workers`` 1 runs inline; otherwise Dask (local processes,
    default one per CPU, or the cluster at ``scheduler``). On Ctrl-C raises
    :class:`pzc.util.parallel.Interrupted` whose ``finished`` maps point index -> row."""
    from pzc.util.parallel import Interrupted, parallel_map

    points = study.points
    if workers is None:
        workers = os.cpu_count() or 1

    def arrived(done: int, total: int, i: int, solved: dict) -> None:
        if on_done:
            on_done(done, total, _row(points[i], solved))

    try:
        solved = parallel_map(run_point, points, args=(config,), workers=workers, scheduler=scheduler,
                              on_result=arrived, on_error=_worker_failed)
    except Interrupted as stop:
        raise Interrupted({i: _row(points[i], s) for i, s in stop.finished.items()}) from None
    return [_row(p, s) for p, s in zip(points, solved)]


def _worker_failed(exc: BaseException) -> dict:
    """A point whose worker died or could not import pzc (run_point catches the rest)."""
    return {"status": "error", "checked": False, "message": f"{type(exc).__name__}: {exc}"}


def row_ok(row: dict) -> bool:
    return row.get("status") in ("optimal", "feasible") and bool(row.get("checked"))


def is_missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))

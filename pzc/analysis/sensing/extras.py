"""The rest of thesis 4.3-4.4 on request, after `pzc schedule`'s three steps: the plot of
the reduced objective (Figs 4.3, 4.5), the on-board update table (4.4.2.4), the fewest
updates (4.3 case 2), the brute force over every time pair (Fig 4.4), the responses
(Figs 4.7, 4.8) and the full-measurement curve (Fig 4.2)."""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Optional

import numpy as np

from pzc.analysis.sensing import schedule as sch
from pzc.diagnostics import UsageError


@dataclass(frozen=True)
class Requests:
    """What `pzc schedule` was asked for beyond the schedule (None / False: not asked)."""

    plot: Optional[str] = None  # an image path
    table: Optional[str] = None  # a .json path
    header: Optional[str] = None  # a .h path
    table_plot: Optional[str] = None  # an image path
    reduce_updates: bool = False
    brute_force: bool = False
    responses: Optional[str] = None  # an image path
    full_measurement: Optional[str] = None  # an image path
    workers: int = 1
    scheduler: Optional[str] = None
    progress: bool = True  # a progress bar on stderr for the brute force

    @classmethod
    def of(cls, options, progress: bool = True) -> "Requests":
        """The requests among ``options``, an object with an attribute per field but
        ``progress`` (`pzc schedule`'s parsed arguments)."""
        return cls(**{f.name: getattr(options, f.name) for f in fields(cls) if f.name != "progress"},
                   progress=progress)


def schedule_extras(found, task, asked: Requests) -> dict:
    """Draw and write what ``asked`` names; {JSON key: value, ..., "lines": report lines}."""
    if asked.plot:
        from pzc.analysis.sensing.plots import plot_single_measurement, plot_two_measurements

        draw = plot_single_measurement if len(found.times) == 1 else plot_two_measurements
        draw(found.plant, asked.plot)  # Fig 4.3, or Fig 4.5 for two measurements
    if asked.table or asked.header or asked.table_plot:
        write_update_table(found, task, asked.table, asked.header, asked.table_plot)
    out: dict = {"lines": []}
    delay = task.sensing.delay
    resolvers = found.resolvers(asked.workers, asked.scheduler)
    if asked.reduce_updates:
        plan = sch.reduce_updates(found.plant, found.times, found.nominal, found.samples, found.seed,
                                  delay, found.expected, resolver_for=resolvers)
        out["update_reduction"] = {"update_times": list(plan.update_times), "holds": plan.holds,
                                   "monte_carlo_error": plan.monte_carlo.mean,
                                   "assumption_term": plan.monte_carlo.assumption_mean, "note": plan.note}
        out["lines"].append(f"update reduction (4.3 case 2): updates at "
                            f"{', '.join(map(str, plan.update_times))}: {plan.note}")
    if asked.brute_force:
        out["brute_force"], line = brute_force(found, asked)
        out["lines"].append(line)
    if asked.responses:
        from pzc.analysis.sensing.responses import plot_responses, responses

        plot_responses(responses(found.plant, found.nominal, found.samples, found.seed, delay,
                                 resolver_for=resolvers), asked.responses, task.sample)
    if asked.full_measurement:
        out["full_measurement"], line = full_measurement(found, asked.full_measurement, resolvers)
        out["lines"].append(line)
    return out


def full_measurement(found, path: str, resolvers, first: int = 8) -> tuple[dict, str]:
    """Fig 4.2: eq 4.22 against the Monte Carlo with on-off updates, from T_l = ``first``."""
    from pzc.analysis.sensing.plots import plot_full_measurement_mc

    formula, mc = sch.full_measurement_mc(found.plant, found.nominal, found.samples, found.seed,
                                          resolver_for=resolvers)
    plot_full_measurement_mc(formula, mc, path, first=first)
    best = int(np.argmin(mc)) + first
    return ({"first": first, "formula": formula.tolist(), "monte_carlo": mc.tolist()},
            f"full measurement (Fig 4.2): the Monte Carlo with on-off updates is "
            f"lowest at T_l = {best} ({mc.min():.4g}); eq 4.22 alone keeps falling")


def brute_force(found, asked: Requests) -> tuple[dict, str]:
    """Fig 4.4: every (T_l, T_u) pair, with a progress bar on stderr."""
    from pzc.util.progress import progress_bar

    with progress_bar(asked.progress, label="pairs") as bar:
        on = (lambda done, total, i, row: bar(done, total, {"status": "optimal", "checked": True})) \
            if bar else None
        grid = sch.brute_force_pairs(found.plant, found.nominal, found.samples, found.seed,
                                     workers=asked.workers, scheduler=asked.scheduler, on_result=on,
                                     level_task=found.level_task)
    T_l, T_u = (int(v) for v in np.unravel_index(np.nanargmin(grid), grid.shape))
    best = float(grid[T_l, T_u])
    problems = sch.brute_force_problems(found.plant, found.samples)
    line = (f"brute force (Fig 4.4): best pair T_l = {T_l}, T_u = {T_u}: {best:.4g}; "
            f"{problems} integer problems against the reduced strategy's {found.integer_problems}")
    return ({"best": [T_l, T_u], "error": best, "integer_problems": problems,
             "grid": [[None if np.isnan(v) else float(v) for v in row] for row in grid]}, line)


def write_update_table(found, task, json_path: Optional[str] = None,
                       header_path: Optional[str] = None, plot_path: Optional[str] = None) -> None:
    """The update table (:func:`pzc.analysis.sensing.schedule_task.update_table`) as JSON, as a C header
    for a microcontroller (an interval table only) and as a plot (Figs 4.9-4.11)."""
    from pzc.analysis.sensing.tables import c_header, plot_table, table_json
    from pzc.analysis.sensing.schedule_task import update_table
    from pzc.outputs import write_text
    from pzc.report.strict_json import dumps

    table = update_table(found)
    plant = found.level_task.actuators[0].plant
    sensor = task.sensing.sensors[0].signal
    if json_path:
        write_text(json_path, dumps(table_json(table, task.name, sensor)) + "\n")
    if header_path:
        if table.lower is None:
            raise UsageError("--header needs one scalar measurement and one update "
                             "(an interval table); use --table for the sampled one")
        unit = plant.signal_units[plant.signal_index(sensor)]
        write_text(header_path, c_header(table, task.name, sensor, unit))
    if plot_path:
        plot_table(table, plot_path)

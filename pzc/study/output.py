"""A study's rows -> CSV, plot, JSON summary and a text table.

Files are written to a temporary name beside the target and renamed when complete
(:mod:`pzc.outputs`), so an interrupted or failed write leaves nothing half-written.
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Sequence

from pzc.outputs import write_text
from pzc.study.run import is_missing, row_ok


def columns(rows: Sequence[dict]) -> list[str]:
    """All keys in first-seen order (rows of failed points have fewer)."""
    return list(dict.fromkeys(k for row in rows for k in row))


def csv_text(rows: Sequence[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns(rows), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if is_missing(v) else (repr(float(v)) if isinstance(v, float) else v))
                         for k, v in row.items()})
    return buf.getvalue()


def write_csv(rows: Sequence[dict], path: str) -> None:
    write_text(path, csv_text(rows))


#: (row key, quantity, SI unit) of the sweep figure's panels
_PANELS = (("objective", "objective", None), ("energy_J", "energy", "J"), ("power_W", "average power", "W"))


def write_plot(study, rows: Sequence[dict], path: str) -> None:
    """:func:`figure` saved to ``path``."""
    figure(study, rows, path)


def figure(study, rows: Sequence[dict], path=None, *, ax=None):
    """Objective, energy and average power against the first varied value, SI-prefixed
    like the printed table (``nJ``, ``µW``, ``ms``); the objective panel is left out when
    the objective is the energy. One line per combination of the other varied values
    that are not zipped with the first (a zip group is one line). Infeasible points
    leave gaps. ``ax``: the caller's Axes, one per panel (:func:`panel_keys`). Saved to
    ``path`` when given; returns the Figure."""
    from pzc.outputs import finish_figure, panels
    from pzc.report.text import si_axis

    first = study.variations[0]
    along, others = _split_first_group(study)
    groups = _line_groups(rows, others)
    chosen = [p for p in _PANELS if p[0] in panel_keys(rows)]
    fig, axes = panels(ax, len(chosen), (7, 2.4 * len(chosen)), "SweepResult.plot")
    numeric = first.target.kind != "name"
    x_scale, x_unit = si_axis([r[first.path] for r in rows], first.unit) if numeric and first.unit else (1.0, first.unit)
    for panel, (key, quantity, unit) in zip(axes, chosen):
        unit = unit or next((r.get("objective_unit") for r in rows if r.get("objective_unit")), "")
        y_scale, y_unit = si_axis([r.get(key) for r in rows if not is_missing(r.get(key))], unit) \
            if unit in ("J", "W", "V") else (1.0, unit)
        for group, members in groups.items():
            members = sorted(members, key=lambda r: r[first.path]) if numeric else members
            xs = [r[first.path] / x_scale if numeric else r[f"{first.path}.given"] for r in members]
            ys = [math.nan if is_missing(r.get(key)) or not row_ok(r) else r[key] / y_scale for r in members]
            name = ", ".join(f"{v.path.split('.', 2)[-1]}={g}" for v, g in zip(others, group))
            panel.plot(xs, ys, "o-", label=name or None)
        panel.set_ylabel(f"{quantity} [{y_unit}]" if y_unit else quantity)
        if unit == "switches":  # a count: integer ticks, also when every point has the same
            from matplotlib.ticker import MaxNLocator

            panel.yaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))
        panel.grid(True, alpha=0.3)
        if others:
            panel.legend(fontsize=7, loc="best")
    zipped = f" (zipped with {', '.join(v.path for v in along[1:])})" if len(along) > 1 else ""
    axes[-1].set_xlabel(first.path + (f" [{x_unit}]" if x_unit else "") + zipped)
    solved = sum(row_ok(r) for r in rows)
    if ax is None:
        fig.suptitle(f"{Path(study.file).name}, task {study.task}: {solved}/{len(rows)} points solved")
    return finish_figure(fig, path, own=ax is None, dpi=110)


def panel_keys(rows: Sequence[dict]) -> list[str]:
    """The row keys the sweep figure draws, one panel each: objective (unless it is the
    energy, which has its own panel), energy_J, power_W."""
    energy_objective = all(r.get("objective_unit") in (None, "J") for r in rows)
    return [key for key, _, _ in _PANELS if not (key == "objective" and energy_objective)]


def _split_first_group(study) -> tuple[list, list]:
    """(the variations zipped with the first, including it: the x axis; the others:
    one line per combination of their values)."""
    group = next((g for g in study.groups if 0 in g), (0,))
    along = [study.variations[i] for i in group]
    return along, [v for i, v in enumerate(study.variations) if i not in group]


def _line_groups(rows: Sequence[dict], others: Sequence) -> dict[tuple, list[dict]]:
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(row[f"{v.path}.given"] for v in others), []).append(row)
    return groups


def summary(study, rows: Sequence[dict], config, csv_path=None, plot_path=None, elapsed=None) -> dict:
    counts: dict[str, int] = {}
    for r in rows:
        counts[r.get("status", "error")] = counts.get(r.get("status", "error"), 0) + 1
    solved = [r for r in rows if row_ok(r) and not is_missing(r.get("objective"))]
    best = min(solved, key=lambda r: r["objective"]) if solved else None
    return {
        "spec": study.file, "task": study.task, "backend": config.backend,
        "combine": study.combine,
        "zip_groups": [[study.variations[i].path for i in g] for g in study.groups if len(g) > 1],
        "variations": [v.to_dict() for v in study.variations],
        "points": len(rows), "solved": sum(row_ok(r) for r in rows), "statuses": counts,
        "best": best, "csv": csv_path, "plot": plot_path, "elapsed_s": elapsed,
        "columns": columns(rows), "rows": list(rows),
    }


def table_cells(study, rows: Sequence[dict], micro: str = "u") -> tuple[list, list]:
    """(heads, body rows of strings): the varied values as given, then the headline
    numbers SI-prefixed (``micro``: the prefix of 1e-6, "u" in the text table)."""
    from pzc.report import format_si

    heads = [v.path for v in study.variations] + ["status", "objective", "energy", "power", "charges", "checked"]
    body = []
    for r in rows:
        obj = r.get("objective")
        unit = r.get("objective_unit", "")
        cells = [r[f"{v.path}.given"] for v in study.variations]
        cells += [r.get("status", ""),
                  "-" if is_missing(obj) else (format_si(obj, "J", micro) if unit == "J" else f"{obj:g} {unit}"),
                  "-" if is_missing(r.get("energy_J")) else format_si(r["energy_J"], "J", micro),
                  "-" if is_missing(r.get("power_W")) else format_si(r["power_W"], "W", micro),
                  "-" if is_missing(r.get("charges")) else str(r["charges"]),
                  "yes" if r.get("checked") else "no"]
        body.append([str(c) for c in cells])
    return heads, body


def text_table(study, rows: Sequence[dict]) -> str:
    """A short human-readable table: varied values as given, then the headline numbers."""
    heads, body = table_cells(study, rows)
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(heads)]
    fmt = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
    return "\n".join([fmt(heads)] + [fmt(b) for b in body])

"""A Result as a figure: signals and inputs against time (thesis Figs 2.4/2.5, 3.11).

The figure is a ``matplotlib.figure.Figure`` of its own or the caller's Axes
(:func:`pzc.outputs.panels`): pzc never switches the process's matplotlib backend.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from pzc.outputs import finish_figure, panels
from pzc.report.result import INPUT_PANEL, Result
from pzc.report.text import display_unit
from pzc.util.engineering import format_si


def plot(result: Result, path: Optional[str] = None, *, ax=None,
         signals: Optional[Sequence[str]] = None):
    """Signals and input against time, like thesis Figs 2.4/2.5: one panel per signal
    (``signals``: the names to draw, default all; ``"input"`` is the input panel with
    the circuit's other nodes), the final boxes shaded. ``ax``: the caller's Axes, one
    per panel. Saved to ``path`` when given; returns the Figure."""
    chosen = result.panel_names() if signals is None else list(signals)
    _check_panels(result, chosen)
    fig, axes = panels(ax, len(chosen), (7, 2.2 * len(chosen)), "Result.plot")
    t_ms = result.t * 1e3
    for axis, name in zip(axes, chosen):
        if name == INPUT_PANEL:
            _input_panel(axis, result, t_ms)
        else:
            _signal_panel(axis, result, name, t_ms)
    axes[-1].set_xlabel("time [ms]")
    if ax is None:
        energy = format_si(result.energy_J or 0.0, "J", "\u00b5")
        fig.suptitle(f"{result.task}: {result.status}, energy {energy}, {result.charges} charging(s)")
    return finish_figure(fig, path, own=ax is None, dpi=110)


def _check_panels(result: Result, chosen: list) -> None:
    from pzc.diagnostics import wrong_argument

    known = result.panel_names()
    unknown = [n for n in chosen if n not in known]
    if unknown or not chosen:
        raise wrong_argument(f"Result.plot: signals={chosen!r} names no panel of task "
                             f"{result.task}" + (f" ({', '.join(map(repr, unknown))})" if unknown else ""),
                             repr(chosen), "some of " + ", ".join(map(repr, known)))


#: points per sample period of the motion drawn between the samples
POINTS_PER_STEP = 12


def between_samples(result: Result, per_step: int = POINTS_PER_STEP) -> Optional[tuple]:
    """(t in s, {signal: values}) of the motion between the samples: the continuous model
    (Ac, Bc) integrated exactly over sub-intervals of Ts with each step's input held
    (the zero-order hold the sampled plant assumes, thesis eq 2.2). None without a
    continuous model (an actuator given by discrete matrices) or a sequence."""
    from pzc.physics.sampling import held_input_path

    loads = getattr(result, "continuous", None)
    if not loads or not result.sequence:
        return None
    h = result.sample_s / per_step
    values = [held_input_path(Ac, Bc, inputs, result.sample_s, per_step, x0=x0) @ np.asarray(S).T
              for Ac, Bc, S, x0, inputs in loads]
    t = np.arange(result.steps * per_step + 1) * h
    signals = np.hstack(values)
    return t, {name: signals[:, i] for i, name in enumerate(result.signal_names)}


def _signal_panel(ax, result: Result, name: str, t_ms: np.ndarray) -> None:
    unit = result.signal_units[result.signal_names.index(name)]
    fine = between_samples(result)
    if fine is not None:
        ax.plot(fine[0] * 1e3, fine[1][name], "b-", lw=1.2, label="continuous model")
    if result.sequence:  # an infeasible task has no trajectory: the panel shows the box alone
        ax.plot(t_ms, result.signals[name], "b." if fine is not None else "b.-", label="samples")
    if name in result.targets:
        lo, hi = result.targets[name]
        ax.axhspan(lo, hi, xmin=0.95, color="green", alpha=0.3, label="final box")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)
    ax.set_ylabel(f"{name} [{display_unit(unit)}]")
    ax.grid(True, alpha=0.3)


def _input_panel(ax, result: Result, t_ms: np.ndarray) -> None:
    """The input (and the circuit's other nodes, Fig 3.11), held over each step."""
    held = lambda v: np.append(v, v[-1:])  # noqa: E731  (the last step's value to t_N)
    if result.input_V.size:
        ax.step(t_ms, held(result.input_V), where="post", color="r", label="actuator")
    for node, v in list(result.node_V.items())[1:]:
        ax.step(t_ms, held(v), where="post", label=node)
    if len(result.circuit_nodes) > 1:
        ax.legend(loc="best", fontsize=8)
    _mode_names(ax, result, t_ms)
    ax.set_ylabel("voltage [V]")
    ax.grid(True, alpha=0.3)


def _mode_names(ax, result: Result, t_ms: np.ndarray) -> None:
    """The mode (or level) name above the input panel at each step where it changes."""
    from matplotlib.transforms import blended_transform_factory

    above = blended_transform_factory(ax.transData, ax.transAxes)
    for k, name in enumerate(result.sequence):
        if k == 0 or name != result.sequence[k - 1]:
            ax.text(t_ms[k], 1.02, name, transform=above, fontsize=7, rotation=45,
                    ha="left", va="bottom", color="0.25")

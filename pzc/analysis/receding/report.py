"""`pzc simulate` for any circuit: reading the disturbance arguments, the text report and the plot
(both responses and both inputs, like thesis Figs 2.10-2.13)."""
from __future__ import annotations

from typing import Optional

import numpy as np

from pzc.analysis.receding.loop import RecedingResult
from pzc.semantic import units
from pzc.diagnostics import Diagnostic, PzcError
from pzc.grammar import ast
from pzc.outputs import finish_figure, panels
from pzc.report import format_si, warning_lines
from pzc.report.text import display_unit
from pzc.semantic.values import arg_span, parse_values
from pzc.codes import Code

OFFSET_FILE, NOISE_FILE = "<--offset>", "<--noise>"


def parse_offset(text: str) -> float:
    """``2V``, ``-4 V``, ``500mV`` -> volts."""
    values = parse_values(text, 1, OFFSET_FILE)
    if len(values) != 1 or not isinstance(values[0].node, ast.Quantity):
        raise PzcError(Diagnostic(Code.ARGUMENT, f"--offset takes one voltage, got '{text}'",
                                  arg_span(1, len(text) + 1, OFFSET_FILE), text=text,
                                  expected="a voltage with its unit, e.g. 2V or --offset=-4V"))
    return units.to_si(values[0].node, "V", "the input offset")


def parse_noise(text: str, signal_names, signal_units) -> tuple[float, ...]:
    """One standard deviation per signal, in order (``0.001rad,0.1rad/s``) -> SI."""
    values = parse_values(text, 1, NOISE_FILE)
    want = ", ".join(f"{n} [{u}]" for n, u in zip(signal_names, signal_units))
    if len(values) != len(signal_names):
        raise PzcError(Diagnostic(Code.ARGUMENT, f"--noise needs {len(signal_names)} standard "
                                  f"deviation(s), one per signal ({want}); got {len(values)}",
                                  arg_span(1, len(text) + 1, NOISE_FILE), text=text,
                                  expected="e.g. " + ",".join(f"0.001{u}" for u in signal_units)))
    out = []
    for w, name, unit in zip(values, signal_names, signal_units):
        if not isinstance(w.node, ast.Quantity):
            raise PzcError(Diagnostic(Code.DIMENSION, f"the noise on {name} needs a unit",
                                      w.node.span, text=w.text, expected=f"a quantity in {unit}"))
        v = units.to_si(w.node, unit, f"the noise on {name}")
        if v < 0:
            raise PzcError(Diagnostic(Code.SIGN, f"a standard deviation cannot be negative ({w.text})",
                                      w.node.span, text=w.text, expected="a value >= 0"))
        out.append(v)
    return tuple(out)


def noise_on_state(std_signals: tuple[float, ...], S: np.ndarray) -> tuple[float, ...]:
    """Per-state standard deviations from per-signal ones (S square and diagonal: the
    signals are the states up to scale); otherwise a ValueError."""
    S = np.asarray(S, float)
    if S.shape[0] != S.shape[1] or np.count_nonzero(S - np.diag(np.diag(S))):
        raise ValueError("process noise per signal needs signals that are the states "
                         "(a physical actuator, discrete matrices or a transfer function "
                         "without zeros)")
    return tuple(float(s / abs(d)) for s, d in zip(std_signals, np.diag(S)))


def _num(v: float) -> str:
    return f"{v:.6g}"


def render_text(r: RecedingResult) -> str:
    d = r.disturbance
    dist = [f"offset {d.offset_V:+g} V"]
    if d.noise_std is not None:
        dist.append("noise std " + ", ".join(_num(s) for s in d.noise_std) + f" (seed {d.seed})")
    out = [f"task {r.task}: receding horizon over {r.steps} steps of "
           f"{format_si(r.sample_s, 's')} (backend {r.backend}); disturbance: " + "; ".join(dist)]
    for lp in (r.open, r.closed):
        label = "open loop  " if lp.name == "open" else "closed loop"
        seq = " ".join(r.levels[int(l)] for l in lp.levels)
        out.append(f"  {label}: {seq}")
        out.append(f"    energy {format_si(lp.energy_J, 'J')}, {lp.charges} charging(s), "
                   f"{lp.switches} switch(es)")
        for name, (lo, hi) in r.boxes.items():
            v = lp.final[name]
            unit = r.signal_units[r.signal_names.index(name)]
            out.append(f"    final {name} = {_num(v)} {unit}  in [{_num(lo)}, {_num(hi)}]  "
                       + ("ok" if lp.inside[name] else "MISSED"))
        out += r.loop_notes(lp)  # a circuit with a state: where it ends
    if r.fallbacks:
        reason = next(s.reason for s in r.solves if s.fallback)
        out.append(f"  fallback (minimum final error) at step(s) {', '.join(map(str, r.fallbacks))}: "
                   f"the re-optimisation had no solution ({reason})")
    else:
        out.append("  every re-optimisation was feasible (no fallback)")
    t = np.array(r.solve_times)
    out.append(f"  {len(t)} re-solves on {r.resolved_on}: mean {format_si(float(t.mean()), 's')}, "
               f"max {format_si(float(t.max()), 's')}")
    out += [f"  note: {note}" for note in r.notes]
    out += warning_lines(r.warnings)
    return "\n".join(out)


def plot(r: RecedingResult, path: Optional[str] = None, *, ax=None):
    """Both loops' signals, inputs (and node voltages on a circuit with a state) against
    time, like thesis Figs 2.10-2.13; ``ax``: the caller's Axes, one per panel. Saved to
    ``path`` when given; returns the Figure."""
    n = len(r.signal_names)
    nodes = r.node_names  # a circuit with a state: one more panel, its nodes
    t = r.t * 1e3
    rows = n + 1 + bool(nodes)
    fig, axes = panels(ax, rows, (7, 2.2 * rows), "RecedingResult.plot")
    fine = {lp.name: motion_between_samples(r, lp) for lp in (r.open, r.closed)}
    for i, (name, unit) in enumerate(zip(r.signal_names, r.signal_units)):
        ax_i = axes[i]
        for lp, style in ((r.open, "r"), (r.closed, "b")):
            if fine[lp.name] is None:  # no continuous model: the samples joined
                ax_i.plot(t, lp.signals[:, i], style + ".-", label=f"{lp.name} loop")
            else:
                tf, values = fine[lp.name]
                ax_i.plot(tf * 1e3, values[:, i], style + "-", lw=1.2, label=f"{lp.name} loop")
                ax_i.plot(t, lp.signals[:, i], style + ".", ms=4)
        if name in r.boxes:
            lo, hi = r.boxes[name]
            ax_i.axhspan(lo, hi, xmin=0.95, color="green", alpha=0.3, label="final box")
        ax_i.set_ylabel(f"{name} [{display_unit(unit)}]")
        ax_i.grid(True, alpha=0.3)
        ax_i.legend(loc="best", fontsize=8)
    off = r.disturbance.offset_V
    for lp, style in ((r.open, "r"), (r.closed, "b")):
        u = list(lp.input_V + off) + [lp.input_V[-1] + off]
        axes[n].step(t, u, where="post", color=style, label=f"{lp.name} loop input + offset")
    if nodes:
        _plot_nodes(axes[-1], r, t)
    axes[n].set_ylabel("plant input [V]")
    axes[-1].set_xlabel("time [ms]")
    axes[n].grid(True, alpha=0.3)
    axes[n].legend(loc="best", fontsize=8)
    if ax is None:
        fig.suptitle(f"{r.task}: open vs closed loop, offset {off:+g} V")
    return finish_figure(fig, path, own=ax is None, dpi=110)


def motion_between_samples(r: RecedingResult, lp, per_step: int = 12):
    """(t in s, signals) of loop ``lp`` between its samples: from each sample's state the
    continuous model with that step's input held (eq 2.2), so a disturbance's jump at a
    sample stays visible; None without a continuous model."""
    from pzc.physics.sampling import held_input_path

    if r.continuous is None:
        return None
    Ac, Bc, S, inputs = r.continuous
    states = held_input_path(Ac, Bc, inputs[lp.name], r.sample_s, per_step, starts=lp.states)
    return np.arange(len(states)) * (r.sample_s / per_step), states @ np.asarray(S).T


def _plot_nodes(ax, r, t) -> None:
    """Node voltages after each step's mode (c(k) held over sample k), both loops."""
    for c, style, name in ((r.open_nodes, "r", "open"), (r.closed_nodes, "b", "closed")):
        for i, node in enumerate(r.node_names):
            v = list(c[1:, i]) + [c[-1, i]]
            ax.step(t, v, where="post", color=style, ls=("-", "--", ":")[i % 3],
                    label=f"{name} loop {node}")
    ax.set_ylabel("node voltage [V]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)


def argument_sources(offset: Optional[str], noise: Optional[str]) -> dict:
    return {k: v for k, v in ((OFFSET_FILE, offset), (NOISE_FILE, noise)) if v is not None}

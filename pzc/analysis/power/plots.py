"""Plots of the power-system computations (thesis Figs 5.3, 5.6, 5.7).

Each function takes the computed dataclasses and returns its matplotlib Figure
(:func:`pzc.outputs.panels`: the process's backend is left alone), saved to ``path``
when one is given; ``ax`` draws into the caller's Axes instead.
"""
from __future__ import annotations

from pathlib import Path

from pzc.outputs import finish_figure, panels

from .frequency import FrequencyCurve, MaxFrequencyCurve
from .solar import Curves


def plot_iv_pv(curves: list[Curves], path=None, *, ax=None):
    """Fig 5.3: current and power of the array vs voltage, MPP marked (two panels)."""
    fig, (ax_i, ax_p) = panels(ax, 2, (6, 6), "plot_iv_pv")
    for c in curves:
        line, = ax_i.plot(c.voltage, c.current * 1e6, label=f"{c.lux:g} lux")
        ax_p.plot(c.voltage, c.power * 1e6, color=line.get_color())
        ax_i.plot(c.mpp.voltage, c.mpp.current * 1e6, "o", color=line.get_color())
        ax_p.plot(c.mpp.voltage, c.mpp.power * 1e6, "o", color=line.get_color())
    ax_i.set_ylabel("current (µA)")
    ax_p.set_ylabel("power (µW)")
    ax_p.set_xlabel("array voltage (V)")
    ax_i.legend()
    ax_i.set_title("Solar array I-V and P-V (MPP marked)")
    return _save(fig, path, ax is None)


def plot_frequency_vs_half_width(curves: list[FrequencyCurve], path=None, *, ax=None):
    """Fig 5.6: solar-only switching frequency vs window half-width about the MPP."""
    fig, (axis,) = panels(ax, 1, (6, 4), "plot_frequency_vs_half_width")
    for c in curves:
        axis.plot(c.half_widths, c.frequency, label=f"{c.lux:g} lux (MPP {c.v_mpp:.2f} V)")
    axis.set_xlabel("half-width dV about the MPP (V)")
    axis.set_ylabel("chargings per second")
    axis.legend()
    axis.set_title("Available switching frequency vs window about the MPP")
    return _save(fig, path, ax is None)


def plot_max_frequency_vs_lux(curve: MaxFrequencyCurve, path=None, *, ax=None):
    """Fig 5.7: maximum over dV of the solar-only switching frequency vs light."""
    fig, (axis,) = panels(ax, 1, (6, 4), "plot_max_frequency_vs_lux")
    axis.plot(curve.lux, curve.max_frequency, "o-")
    axis.set_xlabel("light intensity (lux)")
    axis.set_ylabel("max chargings per second")
    axis.set_title("Maximum solar-only switching frequency")
    return _save(fig, path, ax is None)


def _save(fig, path, own: bool):
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
    return finish_figure(fig, path, own=own)

"""Plots of the power-system computations (thesis Figs 5.3, 5.6, 5.7), matplotlib Agg.

Each function takes the computed dataclasses and writes one file; it returns the path.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from pzc.outputs import save_figure  # noqa: E402

from .frequency import FrequencyCurve, MaxFrequencyCurve  # noqa: E402
from .solar import Curves  # noqa: E402


def plot_iv_pv(curves: list[Curves], path) -> Path:
    """Fig 5.3: current and power of the array vs voltage, MPP marked."""
    fig, (ax_i, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(6, 6))
    for c in curves:
        line, = ax_i.plot(c.voltage, c.current * 1e6, label=f"{c.lux:g} lux")
        ax_p.plot(c.voltage, c.power * 1e6, color=line.get_color())
        ax_i.plot(c.mpp.voltage, c.mpp.current * 1e6, "o", color=line.get_color())
        ax_p.plot(c.mpp.voltage, c.mpp.power * 1e6, "o", color=line.get_color())
    ax_i.set_ylabel("current (uA)")
    ax_p.set_ylabel("power (uW)")
    ax_p.set_xlabel("array voltage (V)")
    ax_i.legend()
    ax_i.set_title("Solar array I-V and P-V (MPP marked)")
    return _save(fig, path)


def plot_frequency_vs_half_width(curves: list[FrequencyCurve], path) -> Path:
    """Fig 5.6: solar-only switching frequency vs window half-width about the MPP."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for c in curves:
        ax.plot(c.half_widths, c.frequency, label=f"{c.lux:g} lux (MPP {c.v_mpp:.2f} V)")
    ax.set_xlabel("half-width dV about the MPP (V)")
    ax.set_ylabel("chargings per second")
    ax.legend()
    ax.set_title("Available switching frequency vs window about the MPP")
    return _save(fig, path)


def plot_max_frequency_vs_lux(curve: MaxFrequencyCurve, path) -> Path:
    """Fig 5.7: maximum over dV of the solar-only switching frequency vs light."""
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(curve.lux, curve.max_frequency, "o-")
    ax.set_xlabel("light intensity (lux)")
    ax.set_ylabel("max chargings per second")
    ax.set_title("Maximum solar-only switching frequency")
    return _save(fig, path)


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path

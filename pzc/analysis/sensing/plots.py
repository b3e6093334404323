"""Plots of the reduced objective: Figs 4.2 / 4.3 (curves) and 4.5 / 4.6 (two times).

Each returns its matplotlib Figure (:func:`pzc.outputs.panels`: the process's backend is
left alone) and saves it when given a path; matplotlib is imported only on use, so
``import pzc.analysis.sensing`` stays light.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pzc.outputs import finish_figure, panels

from .model import StochasticPlant
from .reduced import full_measurement_curve, scan, single_measurement_curve


def _save(fig, path, own: bool):
    """``fig`` saved to ``path`` (its directory made) when one is given; the Figure."""
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
    return finish_figure(fig, path, own=own, dpi=120, bbox_inches="tight")


def plot_curve(values: np.ndarray, path=None, title: str = "", first: int = 0, *, ax=None):
    """Objective against measurement time T_l, the minimum marked; the Figure."""
    T = np.arange(len(values))[first:]
    vals = np.asarray(values)[first:]
    own = ax is None
    fig, (ax,) = panels(ax, 1, (6, 4), "plot_curve")
    ax.plot(T, vals, "o-")
    best = int(np.argmin(vals))
    ax.plot(T[best], vals[best], "r*", ms=14, label=f"min {vals[best]:.4g} at T_l={T[best]}")
    ax.set(xlabel="measurement time T_l [steps]", ylabel="reduced objective [(rad/s)^2]",
           title=title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(fig, path, own)


def plot_single_measurement(plant: StochasticPlant, path=None, *, ax=None):
    """Fig 4.3: eq 4.14 / A.4 for T_l = 0..N-1; the Figure."""
    return plot_curve(single_measurement_curve(plant), path,
                      f"one measurement (eq 4.14), {plant.name}", ax=ax)


def plot_full_measurement(plant: StochasticPlant, path=None, first: int = 8, *, ax=None):
    """Fig 4.2: eq 4.22 (C = I, R = 0), shown from T_l = 8 as in the thesis; the Figure."""
    return plot_curve(full_measurement_curve(plant), path,
                      f"full noiseless measurement (eq 4.22), {plant.name}", first, ax=ax)


def plot_two_measurements(plant: StochasticPlant, path=None, *, ax=None):
    """Figs 4.5 / 4.6: eq B.4 over all T_l1 < T_l2 as a heat map (blank below the
    diagonal); the Figure."""
    result = scan(plant, 2)
    grid = np.full((plant.N, plant.N), np.nan)
    grid[result.times[:, 1], result.times[:, 0]] = result.objective
    own = ax is None
    fig, (ax,) = panels(ax, 1, (6, 5), "plot_two_measurements")
    im = ax.imshow(grid, origin="lower", cmap="viridis")
    t1, t2 = result.best_times
    ax.plot(t1, t2, "r*", ms=14, label=f"min {result.best_value:.4g} at ({t1}, {t2})")
    fig.colorbar(im, ax=ax, label="reduced objective [(rad/s)^2]")
    ax.set(xlabel="T_l1 [steps]", ylabel="T_l2 [steps]",
           title=f"two measurements (eq B.4), {plant.name}")
    ax.legend(loc="lower right")
    return _save(fig, path, own)


def write_section_4_4_plots(directory, reading: str = "check") -> list[Path]:
    """All four figures of section 4.4 for one reading, into ``directory``; their paths."""
    from .cases import section_4_4
    d = Path(directory)
    low, high = section_4_4(reading, 10.0), section_4_4(reading, 50.0)
    figures = [(plot_full_measurement, low.full_measurement(), "fig4_2"),
               (plot_single_measurement, low, "fig4_3"), (plot_two_measurements, low, "fig4_5"),
               (plot_two_measurements, high, "fig4_6")]
    paths = [d / f"{name}_{reading}.png" for _, _, name in figures]
    for (draw, plant, _), path in zip(figures, paths):
        draw(plant, path)
    return paths


def plot_full_measurement_mc(formula: np.ndarray, mc: np.ndarray, path=None, first: int = 8, *, ax=None):
    """Fig 4.2: eq 4.22 against the Monte Carlo with exact on-off updates (C = I, R = 0);
    the Figure."""
    T = np.arange(first, first + len(mc))
    own = ax is None
    fig, (ax,) = panels(ax, 1, (6, 4), "plot_full_measurement_mc")
    ax.plot(T, formula, "o--", label="eq 4.22 (unconstrained update)")
    ax.plot(T, mc, "s-", label="Monte Carlo, on-off update")
    ax.set(xlabel="measurement (and update) time T_l [steps]", ylabel="mean error [(rad/s)^2]",
           title="full measurement, no noise (Fig 4.2)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(fig, path, own)

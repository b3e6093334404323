"""PNG plots of the reduced objective: Figs 4.2 / 4.3 (curves) and 4.5 / 4.6 (two times).

matplotlib is imported here only (Agg back end), so ``import pzc.analysis.sensing``
stays light.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pzc.outputs import save_figure

from .model import StochasticPlant
from .reduced import full_measurement_curve, scan, single_measurement_curve


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=120, bbox_inches="tight")
    _pyplot().close(fig)
    return path


def plot_curve(values: np.ndarray, path, title: str, first: int = 0) -> Path:
    """Objective against measurement time T_l, the minimum marked."""
    plt = _pyplot()
    T = np.arange(len(values))[first:]
    vals = np.asarray(values)[first:]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(T, vals, "o-")
    best = int(np.argmin(vals))
    ax.plot(T[best], vals[best], "r*", ms=14, label=f"min {vals[best]:.4g} at T_l={T[best]}")
    ax.set(xlabel="measurement time T_l [steps]", ylabel="reduced objective [(rad/s)^2]",
           title=title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_single_measurement(plant: StochasticPlant, path) -> Path:
    """Fig 4.3: eq 4.14 / A.4 for T_l = 0..N-1."""
    return plot_curve(single_measurement_curve(plant), path,
                      f"one measurement (eq 4.14), {plant.name}")


def plot_full_measurement(plant: StochasticPlant, path, first: int = 8) -> Path:
    """Fig 4.2: eq 4.22 (C = I, R = 0), shown from T_l = 8 as in the thesis."""
    return plot_curve(full_measurement_curve(plant), path,
                      f"full noiseless measurement (eq 4.22), {plant.name}", first)


def plot_two_measurements(plant: StochasticPlant, path) -> Path:
    """Figs 4.5 / 4.6: eq B.4 over all T_l1 < T_l2 as a heat map (blank below the diagonal)."""
    plt = _pyplot()
    result = scan(plant, 2)
    grid = np.full((plant.N, plant.N), np.nan)
    grid[result.times[:, 1], result.times[:, 0]] = result.objective
    fig, ax = plt.subplots(figsize=(6, 5))
    im = ax.imshow(grid, origin="lower", cmap="viridis")
    t1, t2 = result.best_times
    ax.plot(t1, t2, "r*", ms=14, label=f"min {result.best_value:.4g} at ({t1}, {t2})")
    fig.colorbar(im, ax=ax, label="reduced objective [(rad/s)^2]")
    ax.set(xlabel="T_l1 [steps]", ylabel="T_l2 [steps]",
           title=f"two measurements (eq B.4), {plant.name}")
    ax.legend(loc="lower right")
    return _save(fig, path)


def write_section_4_4_plots(directory, reading: str = "check") -> list[Path]:
    """All four figures of section 4.4 for one reading, into ``directory``."""
    from .cases import section_4_4
    d = Path(directory)
    low, high = section_4_4(reading, 10.0), section_4_4(reading, 50.0)
    return [plot_full_measurement(low.full_measurement(), d / f"fig4_2_{reading}.png"),
            plot_single_measurement(low, d / f"fig4_3_{reading}.png"),
            plot_two_measurements(low, d / f"fig4_5_{reading}.png"),
            plot_two_measurements(high, d / f"fig4_6_{reading}.png")]


def plot_full_measurement_mc(formula: np.ndarray, mc: np.ndarray, path, first: int = 8) -> Path:
    """Fig 4.2: eq 4.22 against the Monte Carlo with exact on-off updates (C = I, R = 0)."""
    plt = _pyplot()
    T = np.arange(first, first + len(mc))
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(T, formula, "o--", label="eq 4.22 (unconstrained update)")
    ax.plot(T, mc, "s-", label="Monte Carlo, on-off update")
    ax.set(xlabel="measurement (and update) time T_l [steps]", ylabel="mean error [(rad/s)^2]",
           title="full measurement, no noise (Fig 4.2)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(fig, path)

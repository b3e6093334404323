"""A Result as a figure: signals and inputs against time (thesis Figs 2.4/2.5, 3.11)."""
from __future__ import annotations

import numpy as np

from pzc.outputs import save_figure
from pzc.report.result import Result
from pzc.report.text import format_si

def plot(result: Result, path: str) -> None:
    """Signals and input against time, like thesis Figs 2.4/2.5."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    states = np.array(result.states)
    n = states.shape[1] if states.size else 0
    t = np.arange(result.steps + 1) * result.sample_s * 1e3
    fig, axes = plt.subplots(n + 1, 1, figsize=(7, 2.2 * (n + 1)), sharex=True)
    axes = np.atleast_1d(axes)
    for i in range(n):
        ax = axes[i]
        name, unit = result.signal_names[i], result.signal_units[i]
        ax.plot(t, states[:, i], "b.-")
        if name in result.targets:
            lo, hi = result.targets[name]
            ax.axhspan(lo, hi, xmin=0.95, color="green", alpha=0.3, label="final box")
            ax.legend(loc="best", fontsize=8)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
    u = list(result.input_V) + ([result.input_V[-1]] if result.input_V else [])
    axes[-1].step(t[: len(u)], u, where="post", color="r", label="actuator")
    for i, node in enumerate(result.circuit_nodes[1:], start=1):  # storage etc. (Fig 3.11)
        v = [row[i] for row in result.circuit_V]
        axes[-1].step(t[: len(v) + 1], v + v[-1:], where="post", label=node)
    if len(result.circuit_nodes) > 1:
        axes[-1].legend(loc="best", fontsize=8)
    axes[-1].set_ylabel("voltage [V]")
    axes[-1].set_xlabel("time [ms]")
    axes[-1].grid(True, alpha=0.3)
    fig.suptitle(f"{result.task}: {result.status}, energy "
                 f"{format_si(result.energy_J or 0.0, 'J')}, {result.charges} charging(s)")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)

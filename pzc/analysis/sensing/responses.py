"""Time responses with and without feedback (thesis Figs 4.7, 4.8).

One sample of the Monte Carlo — the one whose open loop ends worst, as the thesis
picks it — run four ways on the same random numbers: the nominal motion (no noise),
the open loop, one measurement and two measurements (each with one exact integer
update at the last measurement time plus the delay, at the reduced objective's best
times).
"""
from __future__ import annotations

import numpy as np

from pzc.check import recursion
from pzc.outputs import finish_figure, panels

from .model import StochasticPlant
from .onoff import Draws, draws, onoff_closed_loop, open_loop
from .reduced import scan


def responses(plant: StochasticPlant, nominal, samples: int, seed: int, delay: int = 0,
              resolver_for=None) -> dict:
    """{label: (N+1, n) states} for the worst open-loop sample, and that sample's index.
    ``resolver_for``: the update's re-solver factory (pzc.analysis.sensing.schedule)."""
    d = draws(plant, samples, seed)
    weighted, paths = open_loop(plant, nominal, samples, rng=d, record=True)
    worst = int(np.argmax(weighted))
    one = Draws(d.x0[worst:worst + 1], d.w[:, worst:worst + 1], d.v[:, worst:worst + 1])
    latest = plant.N - plant.n - delay
    out = {"nominal": _nominal(plant, nominal), "open loop": paths[worst]}
    for a, label in ((1, "one measurement"), (2, "two measurements")):
        times = scan(plant, a, latest=latest).best_times
        mc = onoff_closed_loop(plant, times, nominal, 1, rng=one, update_times=[times[-1] + delay],
                               record=True, resolver_for=resolver_for)
        out[f"{label} ({', '.join(map(str, times))})"] = mc.states[0]
    return {"sample": worst, "states": out}


def _nominal(plant: StochasticPlant, nominal) -> np.ndarray:
    """The undisturbed motion from the mean start (eq 4.1 with w = v = 0)."""
    return recursion(plant, plant.x0, np.asarray(nominal, dtype=float) * plant.u_on)


def plot_responses(data: dict, path=None, Ts: float = 1.0, names=("theta", "omega"), units=("rad", "rad/s"),
                   *, ax=None):
    """One panel per state (Fig 4.7: the angle, Fig 4.8: the velocity); ``ax``: the
    caller's Axes, one per state. Saved to ``path`` when given; returns the Figure."""
    states = data["states"]
    n = next(iter(states.values())).shape[1]
    fig, axes = panels(ax, n, (7, 3 * n), "plot_responses")
    styles = ["-", "--", ":", "-."]
    for (label, xs), style in zip(states.items(), styles):
        t = np.arange(len(xs)) * Ts * 1e3
        for i, ax in enumerate(np.atleast_1d(axes)):
            ax.plot(t, xs[:, i], style, label=label)
    for i, ax in enumerate(np.atleast_1d(axes)):
        name = names[i] if i < len(names) else f"x{i}"
        unit = units[i] if i < len(units) else ""
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].legend()
    np.atleast_1d(axes)[0].set_title(f"sample {data['sample']}: the worst open loop of the Monte Carlo")
    np.atleast_1d(axes)[-1].set_xlabel("time (ms)")
    return finish_figure(fig, path, own=ax is None, dpi=120)

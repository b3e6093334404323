"""ModeTask (thesis Case 2, eqs 3.16-3.21) -> backend-independent MILP IR.

The explicit, ordered pass chain of :mod:`pzc.lower.mode_passes`:

    mode-indicators            w[k, m] binary, one mode per step (eq 3.18)
    transitions                pairwise exclusion or time-expanded edge flow
    circuit-state              c[k, i] with bounds from pzc.task.bounds
    products-hull / -bigm / -naive
                               p = w·c(k-1) (eq 3.19), guards
    circuit-update             c(k) = sum_m A_m p_m + b_m w_m (eqs 3.16-3.17)
    mode-final-box             each load's final box on its condensed dynamics
    objective                  energy drawn | final node value (eq 3.20) | switches
    mode-charge-limit          at most K closings of the supply switch (eq 3.21)
    scaling                    rows and objective nondimensionalised (Case-1 pass)

Scaling reuses :class:`pzc.lower.passes.scaling.ScaleModel`: every row divided by a
power of two near its largest coefficient (the final-box rows carry 1e-4 rad/V), the
objective by its largest coefficient (energy in J). The voltage columns stay in volts:
their coefficients are O(1) already, and scaling them by ~16 would multiply the row
violation HiGHS tolerates in a MIP (mip_feasibility_tolerance, 1e-6) into ~2e-5 V on
the final node an objective "final" maximises (measured on random_mode_task(16)).

The voltages are Layout.circuit_state, a field of its own: the scaling pass scales
Layout.plant_states (the sparse dynamics of the fixed-level chain) and nothing else.

``lowered.layout`` then holds indicators (Block w), circuit_state (Block c), products,
bounds (the :class:`pzc.task.bounds.ModeBounds` used), formulation and transitions;
``lowered.invert(solution)`` gives the mode sequence, the circuit state and the
objective in physical units.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pzc.task.bounds import mode_bounds
from pzc.lower.mode_passes.charge_limit import ModeChargeLimit
from pzc.lower.mode_passes.edgeflow import ModeEdgeFlow
from pzc.lower.mode_passes.energy import ModeEnergyObjective
from pzc.lower.mode_passes.final_box import ModeFinalBox
from pzc.lower.mode_passes.final_objective import ModeFinalObjective
from pzc.lower.mode_passes.indicators import ModeIndicators
from pzc.lower.mode_passes.pairwise import ModePairwiseExclusion
from pzc.lower.mode_passes.products_bigm import BigMProducts
from pzc.lower.mode_passes.products_hull import HullProducts
from pzc.lower.mode_passes.state import CircuitState
from pzc.lower.mode_passes.switches import ModeSwitchesObjective
from pzc.lower.mode_passes.update import CircuitUpdate
from pzc.task.switched import MODE_OBJECTIVES, ModeTask
from pzc.lower.chain import Chain, Lowered, Pass
from pzc.lower.layout import Layout
from pzc.lower.passes.scaling import ScaleModel
from pzc.ir import IRModel

MODE_TRANSITIONS = ("pairwise", "edgeflow")
MODE_PRODUCTS = ("hull", "bigm", "naive")


class NotLinearisable(ValueError):
    """The task's objective cannot be written as a mixed-integer linear program."""


@dataclass(frozen=True)
class ModeLoweringOptions:
    """Formulation choices for mode automata.

    transitions: "pairwise" (thesis, w[k-1,a] + w[k,b] <= 1) or "edgeflow"
                 (time-expanded path, binary flows).
    products:    "hull" (disaggregated), "bigm" (eq 3.19 with M, m from reachability)
                 or "naive" (eq 3.19 with M = Vmax, m = Vmin as in the thesis).
    scale:       run the scaling pass (rows and objective).

    Defaults by measurement (``benchmarks/mode_formulations.py``, docs/performance.md):
    on the section 3.3.4 automaton the LP bound depends on the products, not on the
    transitions (hull and derived big-M: 18.54 V for max us; hull 237 nJ vs big-M ~0
    for energy drawn), and pairwise + hull was the only combination to prove both N = 20
    optima within 60 s, and the fastest on every instance measured.
    """

    transitions: str = "pairwise"
    products: str = "hull"
    scale: bool = True


def check_linearisable(task: ModeTask) -> None:
    """Raise NotLinearisable for objectives outside MILP (eq 3.12 on a dynamic circuit)."""
    if task.objective not in MODE_OBJECTIVES:
        raise ValueError(f"unknown objective {task.objective!r}; expected one of {MODE_OBJECTIVES}")
    if task.objective == "energy" and task.energy_convention == "quadratic":
        raise NotLinearisable(
            f"task {task.name!r}: the quadratic supply energy of eq 3.12, "
            "C·(Vs² - c(k-1)²) on entering a supplied mode, depends on the square of the "
            "previous node voltage, which on a dynamic (Case-2) circuit is a continuous "
            "variable: the objective is concave in it and cannot be written as a "
            "mixed-integer linear program. Use `energy drawn` (C·Vs·(Vs - c(k-1)), the "
            "energy a constant-voltage supply delivers, linear) or `--backend enumerate`, "
            "which evaluates eq 3.12 exactly on every mode sequence.")


def mode_pass_chain(task: ModeTask, options: ModeLoweringOptions) -> list[Pass]:
    chain: list[Pass] = [ModeIndicators()]
    chain.append(ModeEdgeFlow() if options.transitions == "edgeflow" else ModePairwiseExclusion())
    chain.append(CircuitState(naive=options.products == "naive"))
    chain.append(HullProducts() if options.products == "hull"
                 else BigMProducts(naive=options.products == "naive"))
    chain += [CircuitUpdate(), ModeFinalBox()]
    chain.append({"energy": ModeEnergyObjective, "final": ModeFinalObjective,
                  "switches": ModeSwitchesObjective}[task.objective]())
    chain.append(ModeChargeLimit())
    if options.scale:
        chain.append(ScaleModel())
    return chain


def lower_modes(task: ModeTask, options: ModeLoweringOptions = ModeLoweringOptions()) -> Lowered:
    """Run the mode pass chain; ``result.ir`` is what back ends receive, and
    ``result.invert`` maps their solutions back to the task."""
    if options.transitions not in MODE_TRANSITIONS or options.products not in MODE_PRODUCTS:
        raise ValueError(f"unknown mode formulation {options}; transitions in "
                         f"{MODE_TRANSITIONS}, products in {MODE_PRODUCTS}")
    check_linearisable(task)
    return Chain(mode_pass_chain(task, options)).lower(mode_start(task))


def mode_start(task: ModeTask) -> Lowered:
    """The chain's input: the task, an empty IR and the bounds every pass uses."""
    return Lowered(task, IRModel(name=task.name), Layout(bounds=mode_bounds(task)))


def product_residual(lowered: Lowered, x_unscaled: np.ndarray) -> float:
    """Largest |p[k-1, m, i] - w[k, m]·c_i(k-1)| of a solution, in volts: how far the
    linearised products are from the products they stand for (0 for an exact solution;
    of the order of HiGHS's mip_feasibility_tolerance times M otherwise). A switched-off
    mode that still moves the circuit shows up here."""
    w, c, p = lowered.layout.indicators, lowered.layout.circuit_state, lowered.layout.products
    x = np.asarray(x_unscaled)
    if p.size == 0:
        return 0.0
    W, Cs, P = x[w.slice].reshape(w.shape), x[c.slice].reshape(c.shape), x[p.slice].reshape(p.shape)
    exact = W[1:, :, None] * Cs[:-1, None, :]
    return float(np.max(np.abs(P - exact)))

"""SwitchedTask -> IR: the one lowering chain, its passes chosen by predicates on the task.

:func:`default_chain` picks the passes the way cvxpy's solving chain picks its
reductions: by what the problem is, not by which type it has. Every switched task gets
the mode indicators, the transitions, the final boxes of every load, its objective, the
charge limit and the scaling. What lies between depends on
:attr:`SwitchedTask.is_finite_state` (every A_m = 0, a circuit with fixed levels,
thesis Case 1):

    finite-state tasks     the node voltage is c(k) = Σ b_m w[k, m], so the plant is
                           written on u(k) = Σ V_l z[k, l] directly (condensed or sparse
                           dynamics, the initial state); no circuit state, no products
    circuits               circuit state c[k, i], the products w·c(k-1) (hull, derived
                           big-M or naive M, eq 3.19) and the circuit update
                           c(k) = Σ A_m p_m + b_m w_m (eqs 3.16-3.17)

:func:`lower` runs the chain; the :class:`Lowered` it returns inverts a back end's
solution (``lowered.invert(solution)``): the scaling undone, the mode sequence decoded
from the indicators and, on circuits, the circuit state read from c.

The voltages of a circuit stay in volts: their coefficients are O(1) already, and
scaling them by ~16 would multiply the row violation HiGHS tolerates in a MIP
(mip_feasibility_tolerance, 1e-6) into ~2e-5 V on the final node an objective "final"
maximises (measured on random_mode_task(16)); the scaling pass scales only
Layout.plant_states, the plant states of sparse dynamics.
"""
from __future__ import annotations

import numpy as np

from pzc.ir import IRModel
from pzc.lower.chain import Chain, Lowered, Pass
from pzc.lower.layout import Layout
from pzc.lower.options import LoweringOptions
from pzc.lower.passes.charge_limit import ChargeLimit
from pzc.lower.passes.circuit_state import CircuitState
from pzc.lower.passes.circuit_update import CircuitUpdate
from pzc.lower.passes.dynamics import CondensedDynamics, SparseDynamics
from pzc.lower.passes.final_box import FinalBox
from pzc.lower.passes.initial_state import InitialState
from pzc.lower.passes.mode_indicators import ModeIndicators
from pzc.lower.passes.objective_energy import EnergyObjective
from pzc.lower.passes.objective_error import ErrorObjective
from pzc.lower.passes.objective_final_node import FinalNodeObjective
from pzc.lower.passes.objective_switches import SwitchesObjective
from pzc.lower.passes.products_bigm import BigMProducts
from pzc.lower.passes.products_hull import HullProducts
from pzc.lower.passes.scaling import ScaleModel
from pzc.lower.passes.transitions_edgeflow import EdgeFlow
from pzc.lower.passes.transitions_pairwise import PairwiseExclusion, TransitionIndicators
from pzc.task.bounds import mode_bounds
from pzc.task.switched import Objective, SwitchedTask


class NotLinearisable(ValueError):
    """The task's objective cannot be written as a mixed-integer linear program."""


def check_linearisable(task: SwitchedTask) -> None:
    """Raise NotLinearisable for objectives outside MILP (eq 3.12 on a dynamic circuit)."""
    if task.is_finite_state:
        return  # c(k-1) is fixed by the previous mode: eq 3.12 is an edge constant
    if task.objective == Objective.ERROR:
        raise NotLinearisable(
            f"task {task.name!r}: `minimize error` is written on the plant of a circuit "
            "with fixed levels; on a circuit with a continuous state use final boxes")
    if task.objective == Objective.ENERGY and task.energy_convention == "quadratic":
        raise NotLinearisable(
            f"task {task.name!r}: the quadratic supply energy of eq 3.12, "
            "C·(Vs² - c(k-1)²) on entering a supplied mode, depends on the square of the "
            "previous node voltage, which on a dynamic (Case-2) circuit is a continuous "
            "variable: the objective is concave in it and cannot be written as a "
            "mixed-integer linear program. Use `energy drawn` (C·Vs·(Vs - c(k-1)), the "
            "energy a constant-voltage supply delivers, linear) or `--backend enumerate`, "
            "which evaluates eq 3.12 exactly on every mode sequence.")


def start(task: SwitchedTask) -> Lowered:
    """The chain's input: the task, an empty IR and, on circuits, the reachable modes and
    node boxes (:func:`pzc.task.bounds.mode_bounds`) every M and variable bound uses."""
    if task.is_finite_state:
        return Lowered(task, IRModel(name=task.name))
    return Lowered(task, IRModel(name=task.name), Layout(bounds=mode_bounds(task)))


def default_chain(task: SwitchedTask, options: LoweringOptions = LoweringOptions()) -> list[Pass]:
    """The passes that lower ``task`` under ``options``, in order."""
    o, finite = options.validate(), task.is_finite_state
    chain: list[Pass] = [ModeIndicators(finite), *_transitions(finite, o)]
    chain += _finite_state_plant(o) if finite else _circuit(o)
    chain += [FinalBox(finite), _objective(task), ChargeLimit(finite)]
    return chain + [ScaleModel()] if o.scale else chain


def lower(task: SwitchedTask, options: LoweringOptions = LoweringOptions()) -> Lowered:
    """Run the chain; the result's ``ir`` is what back ends receive, and its ``invert``
    maps their solutions back to the task."""
    chain = default_chain(task, options)
    check_linearisable(task)
    return Chain(chain).lower(start(task))


def _transitions(finite: bool, o: LoweringOptions) -> list[Pass]:
    """Legal transitions; finite-state tasks also get the edge indicators e their edge
    costs are written on (circuits write theirs on w, the products and the flows)."""
    if o.transitions == "edgeflow":
        return [EdgeFlow(finite)]
    return [PairwiseExclusion(finite)] + ([TransitionIndicators()] if finite else [])


def _finite_state_plant(o: LoweringOptions) -> list[Pass]:
    """The actuator's plant on u(k) = Σ V_l z[k, l] (eq 2.7 condensed, eq 2.3 sparse)."""
    return [SparseDynamics() if o.dynamics == "sparse" else CondensedDynamics(), InitialState()]


def _circuit(o: LoweringOptions) -> list[Pass]:
    """Circuit state, products w·c(k-1) and the circuit update (eqs 3.16-3.19)."""
    naive = o.products == "naive"
    products = HullProducts() if o.products == "hull" else BigMProducts(naive=naive)
    return [CircuitState(naive=naive), products, CircuitUpdate()]


def _objective(task: SwitchedTask) -> Pass:
    """The objective's pass: energy and switches on both kinds, the final error on
    finite-state tasks (a quadratic in the indicators), the final node value on circuits."""
    objective, finite = Objective(task.objective), task.is_finite_state
    if objective == Objective.ENERGY:
        return EnergyObjective(finite)
    if objective == Objective.SWITCHES:
        return SwitchesObjective(finite)
    if objective == Objective.ERROR and finite:
        return ErrorObjective()
    if objective == Objective.FINAL_NODE and not finite:
        return FinalNodeObjective()
    raise NotLinearisable(f"task {task.name!r}: objective {objective.value!r} has no MILP on "
                          f"a {'finite-state task' if finite else 'circuit with a continuous state'}")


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

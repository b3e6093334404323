"""Independent re-verification of a mode sequence on any switched task, in physical units.

Nothing here reuses the IR, the condensed map, the scaling or a solver's variables:

* the costs are recounted edge by edge on the mode graph (``energy_J``, closings of the
  supply switch eq 3.21, mode changes), and every edge and guard is re-checked;
* the circuit state c(0..N-1) is re-run from the mode maps in volts (eqs 3.16-3.17; for
  a level circuit, A_m = 0, it is the level's voltage b_m), so the leakage decay of a
  floating node (in the maps, see :class:`pzc.task.switched.Mode`) is in it, and it is
  compared with the solver's own state when one is given;
* every load (the actuators and the loads of robust scenarios) is driven by its node's
  voltage, held over each sample, and its final state is the exact solution of the
  continuous model dx/dt = Ac x + Bc u in physical units (when there is one; else the
  discrete recursion of the given matrices), so an error in discretisation, lowering,
  scaling or a back end shows up as a failed check of its final rows.

The exact solution (``integrator="exact"``, the default) takes each run of a held voltage
u over its whole duration T = length·Ts at once: x(T) = expm(T·[[Ac, Bc·u], [0, 0]]) [x; 1]
(the affine system with the input folded into its generator). It uses Ac, Bc, the
voltages and the durations only: not the sampled A, B, not the per-sample exponential of
the discretisation (eq 2.3), not the IR. ``integrator="ode"`` integrates the same runs
numerically with ``scipy.integrate.solve_ivp`` (DOP853, Radau when stiff) instead; the
slow tests compare both on every example (tests/test_check_integrators.py). The exact
form is the default because importing scipy.integrate is a fifth of a compile's start-up
(docs/performance.md, "Start-up").
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from pzc.task.plant import DiscretePlant, FinalRow
from pzc.task.switched import Load, SwitchedTask

# A final value counts as inside its box when it is within this fraction of the
# tolerance outside it: solvers accept rows violated by ~1e-9 in scaled units.
BOX_SLACK = 1e-6

#: |fastest eigenvalue| x run length above which a run counts as stiff (explicit DOP853
#: would need more steps than this)
STIFF_STEPS = 1e5

EXACT = "exact solution of the continuous model, one matrix exponential per held voltage"
INTEGRATED = "ODE integration of the continuous model"
#: the check's ways to the final state of a continuous model: ``exact`` (default), ``ode``
INTEGRATORS = ("exact", "ode")
RECURSION = "discrete recursion of the given matrices"
CIRCUIT_RERUN = "circuit re-run from the mode maps"


@dataclass(frozen=True)
class SequenceCost:
    """The recount of a sequence on the mode graph; ``legal`` False (and NaN energy) at the
    first step whose edge or guard forbids it, ``illegal_step``."""

    energy_J: float
    charges: int
    switches: int
    legal: bool
    illegal_step: int = -1


@dataclass(frozen=True)
class Check:
    circuit: np.ndarray  # (N, n_c) node voltages c(0..N-1), re-run from the mode maps
    states: tuple  # per load: (N+1, n) states of the discrete recursion
    signals: np.ndarray  # (N+1, sum of m) the actuators' signals (recursion), load order
    final: dict  # actuator signal label -> value at step N (independent simulation)
    inside: dict  # actuator final-line label -> bool
    legal: bool
    ok: bool  # legal and every final line of every load (scenarios too) inside its box
    method: str
    max_deviation: float  # largest |recursion - continuous model| final signal over the loads
    cost: SequenceCost
    state_deviation: Optional[float] = None  # max |solver c - re-run c| in V, when given
    error: Optional[float] = None  # ``minimize error``: sum w (s(N) - target)² of ``final``
    scenario_inside: dict = field(default_factory=dict)  # robust loads' final lines -> bool

    @property
    def outside(self) -> list:
        """Labels of the final lines (actuators, then scenarios) the simulation misses."""
        return [k for d in (self.inside, self.scenario_inside) for k, ok in d.items() if not ok]


def signal_label(task: SwitchedTask, j: int, name: str) -> str:
    """Signals of the first load keep their names; the others get ``load.signal``."""
    return name if j == 0 else f"{task.loads[j].name}.{name}"


# ---------------------------------------------------------------- the recount
def sequence_cost(task: SwitchedTask, modes) -> SequenceCost:
    """Recount energy (step energy of the task's convention, eq 2.5 / 3.12 plus the holds
    of eq 3.13), closings of the supply switch and switches of a mode sequence."""
    succ = task.successors()
    prev, c = task.mode_index(task.initial_mode), task.c0.astype(float)
    energy, charges, switches = 0.0, 0, 0
    for k, m in enumerate(map(int, modes)):
        if m not in succ[prev] or not task.modes[m].allows(c):
            return SequenceCost(np.nan, 0, 0, False, k)
        edge = task.edge(prev, m)
        energy += task.step_energy(prev, m, c)
        charges += edge["charges"]
        switches += edge["switch"]
        c, prev = task.modes[m].apply(c), m
    return SequenceCost(energy, charges, switches, True)


def objective_value(task: SwitchedTask, check: Check) -> Optional[float]:
    """The task's objective in physical units from the independent recount: energy (J),
    switches, the final error of the simulation (``minimize error``) or the last value of
    the objective node (eq 3.20); None for an illegal sequence."""
    if not check.cost.legal:
        return None
    if task.objective == "error":
        return check.error
    if task.objective == "final":
        c = check.circuit[-1] if len(check.circuit) else task.c0
        return float(c[task.objective_node])
    return float(check.cost.energy_J if task.objective == "energy" else check.cost.switches)


# ------------------------------------------------------------- the simulation
def recursion(plant: DiscretePlant, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """States x(0..N) of x(k+1) = A x(k) + B u(k) (eq 2.3)."""
    A, B = plant.A, plant.B
    xs = np.empty((len(u) + 1, A.shape[0]))
    xs[0] = x0
    for k, uk in enumerate(u):
        xs[k + 1] = A @ xs[k] + B * uk
    return xs


def constant_runs(u: np.ndarray) -> list[tuple[float, int]]:
    """(voltage, number of samples) for each run of equal consecutive inputs."""
    runs: list[tuple[float, int]] = []
    for uk in u:
        if runs and runs[-1][0] == uk:
            runs[-1] = (uk, runs[-1][1] + 1)
        else:
            runs.append((float(uk), 1))
    return runs


def integrate(plant: DiscretePlant, x0: np.ndarray, u: np.ndarray, integrator: str = "exact") -> np.ndarray:
    """Final state of dx/dt = Ac x + Bc u under the held voltages ``u``, one solution per
    run of a held voltage (a switching sequence has few runs, so this stays cheap for long
    N): exactly (``exact``) or by numerical integration (``ode``)."""
    if integrator not in INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r}: one of {', '.join(INTEGRATORS)}")
    held = exact_held_run if integrator == "exact" else ode_held_run
    x = np.asarray(x0, dtype=float).copy()
    for uk, length in constant_runs(u):
        x = held(plant.Ac, plant.Bc, x, uk, length * plant.Ts)
    return x


def exact_held_run(Ac: np.ndarray, Bc: np.ndarray, x: np.ndarray, u: float, span: float) -> np.ndarray:
    """x(span) of dx/dt = Ac x + Bc u with u constant, from x(0) = x: the state [x; 1] of
    the homogeneous system with generator [[Ac, Bc·u], [0, 0]] is expm(span·generator)
    [x; 1]. Scaling and squaring keeps stiff actuators (poles at -2e10 1/s) exact."""
    import scipy.linalg

    n = Ac.shape[0]
    generator = np.zeros((n + 1, n + 1))
    generator[:n, :n], generator[:n, n] = Ac, Bc * u
    return scipy.linalg.expm(span * generator)[:n] @ np.append(x, 1.0)


def ode_held_run(Ac: np.ndarray, Bc: np.ndarray, x: np.ndarray, u: float, span: float) -> np.ndarray:
    """x(span) of dx/dt = Ac x + Bc u with u constant, by ``solve_ivp`` (DOP853; Radau when
    the run is stiff)."""
    import scipy.integrate

    fastest = float(np.max(np.abs(np.linalg.eigvals(Ac)))) if Ac.size else 0.0
    # an explicit method needs ~|lambda|*T steps: a stiff actuator (e.g. a damping pole
    # at -2e10 1/s) would take billions, so those runs go to the implicit Radau method
    stiff = fastest * span > STIFF_STEPS
    method = {"method": "Radau", "jac": Ac} if stiff else {"method": "DOP853"}
    sol = scipy.integrate.solve_ivp(lambda t, y: Ac @ y + Bc * u, (0.0, span), x,
                                    rtol=1e-11, atol=1e-14, **method)
    return sol.y[:, -1]


@dataclass(frozen=True)
class _LoadRun:
    """One load under the sequence: recursion states, the independent final signals and
    the method that gave them."""

    states: np.ndarray
    final: np.ndarray
    method: str
    deviation: float


def _run_load(load: Load, u: np.ndarray, integrator: str) -> _LoadRun:
    xs = recursion(load.plant, load.x0, u)
    S = load.plant.S
    if load.plant.Ac is not None:
        x_final = integrate(load.plant, load.x0, u, integrator)
        method = EXACT if integrator == "exact" else INTEGRATED
    else:
        x_final, method = xs[-1], RECURSION
    s_final = S @ x_final
    deviation = float(np.max(np.abs(s_final - S @ xs[-1]))) if len(u) else 0.0
    return _LoadRun(xs, s_final, method, deviation)


def in_box(row: FinalRow, value: float) -> bool:
    """Is a final signal inside its line's box, up to BOX_SLACK of the tolerance? A
    target-only line (``minimize error``) is no constraint."""
    if not row.is_box:
        return True
    slack = BOX_SLACK * row.tolerance
    return bool(row.lo - slack <= value <= row.hi + slack)


def check(task: SwitchedTask, modes, state: Optional[np.ndarray] = None,
          integrator: str = "exact") -> Check:
    """Re-verify a mode sequence independently: recount, circuit re-run, every load
    simulated and every final line checked. ``state`` is the solver's own circuit state
    (N, n_c), when it has one, to report how far it is from the re-run; ``integrator``
    one of INTEGRATORS (module docstring)."""
    modes = np.asarray(modes, dtype=int)
    cost = sequence_cost(task, modes)
    circuit = task.run(modes)
    runs = [_run_load(load, circuit[:, load.node], integrator) for load in task.loads]
    final, inside, scenario_inside, lines = {}, {}, {}, []
    for j, (load, run) in enumerate(zip(task.loads, runs)):
        names = load.plant.signal_names
        if not load.scenario:
            final.update({signal_label(task, j, n): float(run.final[i]) for i, n in enumerate(names)})
            lines += [run.final[row.signal] for row in load.final]
        verdicts = inside if not load.scenario else scenario_inside
        for row in load.final:
            verdicts[signal_label(task, j, names[row.signal])] = in_box(row, run.final[row.signal])
    actuators = [(ld, run) for ld, run in zip(task.loads, runs) if not ld.scenario]
    signals = np.hstack([run.states @ ld.plant.S.T for ld, run in actuators])
    method = " and ".join(sorted({run.method for _, run in actuators}))
    if not task.is_finite_state:
        method += "; " + CIRCUIT_RERUN
    deviation = None
    if state is not None and np.shape(state) == circuit.shape:
        deviation = float(np.max(np.abs(state - circuit))) if circuit.size else 0.0
    error = task.final_error(np.array(lines, float)) if task.objective == "error" else None
    ok = cost.legal and all(inside.values()) and all(scenario_inside.values())
    return Check(circuit, tuple(run.states for run in runs), signals, final, inside, cost.legal, ok,
                 method, max(run.deviation for run in runs), cost, deviation, error, scenario_inside)


def next_step_power(task: SwitchedTask, c_final: np.ndarray) -> Optional[float]:
    """Average supply power of repeating the motion (thesis 3.3.4, "remaining steps").

    The actuator (the first load's node) starts the next motion at 0 V, takes back what
    the storage holds with the best single recover mode, then is charged once from the
    supply; the energy of that charging, in the task's convention, over the horizon.
    None when the circuit has no recover or no charge mode."""
    node = task.loads[0].node
    recover = [m for m, mode in enumerate(task.modes) if mode.kind == "recover"]
    charge = [m for m, mode in enumerate(task.modes) if node in mode.supplied]
    if not recover or not charge:
        return None
    start = np.array(c_final, dtype=float)
    start[node] = 0.0
    after = [task.modes[m].apply(start) for m in recover if task.modes[m].allows(start)]
    best = max(after, key=lambda c: c[node], default=start)
    energy = min(task.charge_energy(m, best) for m in charge)
    return float(energy / task.horizon)

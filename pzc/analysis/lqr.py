"""LQR tracking with an integrator: the analog comparison to the on-off optimum (thesis 2.4).

The thesis compares its energy-optimal on-off sequences with "a comparable Linear
Quadratic Regulator": the plant in discrete time, tracking written in error
coordinates, and an integrator added so that (i) the steady-state error goes to zero and
(ii) the integrator state gives the input increment needed for the capacitive loss.
Its cost is eq 2.11, sampled as eq 2.12::

    sum_i  [ (theta(i) - theta_ref)^2 + r u(i)^2 / R ] Ts  +  r 1/2 C u(i) du(i),
    du(i) = u(i+1) - u(i).

This module builds that controller for a task on a circuit with fixed levels (a
finite-state :class:`~pzc.task.switched.SwitchedTask` with one actuator),
simulates it, and reports its energy next to the energy of an on-off level sequence
measured the same ways.

Integrator augmentation
-----------------------
The applied voltage becomes a state and the new input is its increment,
``du(k) = u(k+1) - u(k)``. With the reference equilibrium (x_ref, u_ref) and
z = [x - x_ref; u - u_ref]::

    z(k+1) = [[A, B], [0, 1]] z(k) + [0; 1] du(k)

The reference is the equilibrium whose tracked signal (the signal of the task's
*first* ``final`` row) equals its target: x_ref = (I - A)^-1 B u_ref with
u_ref = target / g, where g = S[sig] (I - A)^-1 B is the plant's DC gain in signal
units per volt. A plant with a pole at 1 (I - A singular) has no such equilibrium and
is rejected with ValueError, as is a zero DC gain. The controller is du = -K z, so u
itself is the integral of the feedback: a constant u_ref is reached with zero error.
Because u is a state, u(0) is the initial voltage (0 V: the actuator starts
discharged) and the first increment acts on u(1) -- the controller loses the first
sample against an on-off sequence, which may apply its level at k = 0.

What happens to the indefinite term
-----------------------------------
The capacitive term of eq 2.12 is not a valid LQR weight. Since
u(i+1)^2 - u(i)^2 = du(i) (2 u(i) + du(i)),

    u(i) du(i) = 1/2 (u(i+1)^2 - u(i)^2) - 1/2 du(i)^2,
    sum_{i=0}^{n-1} u(i) du(i) = 1/2 (u(n)^2 - u(0)^2) - 1/2 sum du(i)^2.

The sum telescopes to a boundary term *minus* a sum of squares: in the pair (u, du) it
is the form [[0, 1/4 C], [1/4 C, 0]] with eigenvalues +-C/4 (indefinite), it puts no
positive weight on du at all, and minimised literally it rewards fast switching. The
design therefore replaces it by the capacitive energy of a step change,
1/2 C du^2 (what the switch resistance dissipates when the actuator voltage is
stepped by du, whatever the resistance), so the weights over z and du are

    Q = Ts S[sig]^T S[sig]  on x - x_ref   (eq 2.12 tracking term),
    Q_u = r Ts / R           on u - u_ref   (eq 2.12 resistive term; 0 if R is None),
    R_du = r 1/2 C           on du.

The resistive weight sits on the *deviation* u - u_ref (error coordinates, as the
thesis writes them); an absolute u^2 would add a linear term that moves the
equilibrium off the target and defeats the integrator. A consequence worth knowing:
Q_u / R_du = 2 Ts / (R C) does not depend on r, so with leakage the controller does
not "give up" as r -> infinity -- the gain tends to that of regulating u alone to
u_ref with the ratio 2 Ts/(RC) (closed-loop pole 1 - sqrt(2Ts/(RC)) roughly), and the
energies of a sweep level off at large r. Without leakage they go to zero.

The Riccati equation is solved by ``scipy.linalg.solve_discrete_are`` on the weights
divided by Ts (the gain is invariant to a common scale; the division keeps the numbers
near one). The simulation is analog and unbounded by default (``peak_u`` reports the
largest |u|, which for small r exceeds the supply); ``clip=True`` saturates the
voltage state to [0, Vs] instead.

Energy measures
---------------
:func:`energy_measures` prices any voltage sequence u(0..N-1) (the LQR trajectory or
the voltages of an on-off level sequence) with the voltage before the horizon
``u_prev`` (0 V) and increments du(k) = u(k) - u(k-1), u(-1) = u_prev:

``supply_J``      C Vs sum max(du, 0): energy drawn from a constant-voltage supply Vs
                  through a linear (or switching) stage. Every rise draws the charge
                  C du at Vs; falls are dumped to ground. For on-off 0 -> U = Vs this is
                  C U^2 per charging -- the pzc ``energy`` objective's switching part.
``thesis_eq2_5_J`` C sum du^2: the form of eq 2.5 in volts, which charges rises and
                  falls alike (about twice the supply energy for on-off sequences).
``half_CuDu_J``   1/2 C sum |u(k-1) du(k)|: eq 2.12's capacitive term with the voltage
                  *before* the step, as written, taken in absolute value so it cannot
                  go negative. For on-off sequences it is zero on a charge from 0 V and
                  1/2 C U^2 on each discharge, so it is a curiosity, not an energy.
``hold_J``        sum u(k)^2 / R Ts: eq 2.6 (cost-to-hold, dissipation in the leakage
                  R); 0 when R is None.
``total_J``       supply_J + hold_J, the quantity pzc minimises for ``minimize energy``.

``u_end`` optionally closes the sequence with one more transition to that voltage
(e.g. 0 V: return to rest after the horizon), which changes eq 2.5 and half_CuDu.

Reading the comparison: the squared-increment measures (eq 2.5, 1/2 C du^2) reward an
analog input for creeping up in small steps (n steps of U/n cost C U^2/n), so by them
a smooth LQR input looks far cheaper than any on-off sequence; only ``supply_J`` (what a
supply at Vs actually delivers through a linear stage) is a like-for-like comparison.
The thesis's statement that the on-off controller has the smaller capacitive cost
should be checked against ``supply_J``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np
import scipy.linalg

from pzc.task.from_levels import is_level_task
from pzc.task.switched import Load, SwitchedTask

ENERGY_KEYS = ("supply_J", "thesis_eq2_5_J", "half_CuDu_J", "hold_J", "total_J")


# --------------------------------------------------------------------------- energy
def energy_measures(u, C: float, R: Optional[float], Vs: float, Ts: float, u_prev: float = 0.0,
                    u_end: Optional[float] = None) -> dict:
    """The energy of applying voltages ``u`` (one per sample) by every measure above.

    ``u_prev`` is the voltage before the first sample; ``u_end`` (None: no transition)
    adds a last change after the horizon. Holding is counted over the N samples only.
    """
    u = np.asarray(u, dtype=float).ravel()
    pts = np.concatenate(([float(u_prev)], u, [] if u_end is None else [float(u_end)]))
    du = np.diff(pts)
    before = pts[:-1]
    C = float(C)
    hold = 0.0 if not R else float(np.sum(u**2) / R * Ts)
    supply = C * float(Vs) * float(np.sum(np.clip(du, 0.0, None)))
    return {
        "supply_J": supply,
        "thesis_eq2_5_J": C * float(np.sum(du**2)),
        "half_CuDu_J": 0.5 * C * float(np.sum(np.abs(before * du))),
        "hold_J": hold,
        "total_J": supply + hold,
    }


# --------------------------------------------------------------------------- design
def _level(task) -> tuple[SwitchedTask, Load]:
    """The switched task and its one actuator: the comparison is with an on-off
    controller, a circuit with fixed levels (the voltage is the plant input)."""
    if not task.is_finite_state or len(task.actuators) != 1:
        raise ValueError(f"task '{task.name}': the LQR comparison needs one actuator on a "
                         "circuit with fixed levels")
    return task, task.actuators[0]


def _tracked_row(task: SwitchedTask):
    final = _level(task)[1].final
    if not final:
        raise ValueError(f"task '{task.name}': LQR tracking needs a 'final' line naming the "
                         "signal to track and its target")
    return final[0]


def _voltages(task: SwitchedTask) -> np.ndarray:
    """Each level's voltage (the actuator node's value of each constant mode)."""
    return task.mode_values()[:, _level(task)[1].node]


def reference(task: SwitchedTask) -> tuple[np.ndarray, float, float]:
    """(x_ref, u_ref, g): the equilibrium whose tracked signal equals its target, and the
    DC gain g = S[sig] (I - A)^-1 B of that signal (units per volt)."""
    task, act = _level(task)
    p = act.plant
    row = _tracked_row(task)
    n = p.order
    M = np.eye(n) - p.A
    sv = np.linalg.svd(M, compute_uv=False)
    if sv[-1] <= 1e-12 * max(1.0, float(np.linalg.norm(p.A, 2))):
        raise ValueError(
            f"task '{task.name}': the plant has a pole at z = 1 (I - A is singular), so no "
            "constant input holds it at a target; the LQR comparison needs a plant with a "
            "well-defined DC gain")
    xb = np.linalg.solve(M, p.B)  # equilibrium per volt
    g = float(p.S[row.signal] @ xb)
    name = p.signal_names[row.signal]
    if abs(g) <= 1e-300 or not np.isfinite(g):
        raise ValueError(f"task '{task.name}': the DC gain from the input to '{name}' is zero, "
                         "so no constant voltage holds it at its target")
    u_ref = row.target / g
    return xb * u_ref, float(u_ref), g


def augmented(task: SwitchedTask) -> tuple[np.ndarray, np.ndarray]:
    """(Aa, Ba) of z(k+1) = Aa z(k) + Ba du(k), z = [x - x_ref; u - u_ref]."""
    p = _level(task)[1].plant
    n = p.order
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = p.A
    Aa[:n, n] = p.B
    Aa[n, n] = 1.0
    Ba = np.zeros((n + 1, 1))
    Ba[n, 0] = 1.0
    return Aa, Ba


def _capacitance(task: SwitchedTask) -> float:
    capacitance = _level(task)[1].capacitance
    if not capacitance:
        raise ValueError(f"task '{task.name}': the LQR weights its input by the capacitive "
                         "energy 1/2 C du^2; give the actuator a capacitance")
    return float(capacitance)


def lqr_weights(task: SwitchedTask, r: float) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R_du) of the design (see the module docstring), unscaled, in joule-like units."""
    if not (np.isfinite(r) and r > 0):
        raise ValueError(f"LQR weight r must be a positive number, got {r!r}")
    task, act = _level(task)
    p = act.plant
    n = p.order
    row = _tracked_row(task)
    s = p.S[row.signal].astype(float)
    Q = np.zeros((n + 1, n + 1))
    Q[:n, :n] = p.Ts * np.outer(s, s)
    Q[n, n] = 0.0 if not act.leakage else r * p.Ts / float(act.leakage)
    Rdu = np.array([[r * 0.5 * _capacitance(task)]])
    return Q, Rdu


def lqr_gain(task: SwitchedTask, r: float) -> np.ndarray:
    """Infinite-horizon gain K (n+1,) with du = -K z, from the discrete algebraic Riccati
    equation on the augmented system."""
    task = _level(task)[0]
    Aa, Ba = augmented(task)
    Q, Rdu = lqr_weights(task, r)
    scale = task.Ts  # common scale: K is invariant, numbers stay near one
    Qs, Rs = Q / scale, Rdu / scale
    P = scipy.linalg.solve_discrete_are(Aa, Ba, Qs, Rs)
    K = np.linalg.solve(Rs + Ba.T @ P @ Ba, Ba.T @ P @ Aa)
    return K.ravel()


def natural_r(task: SwitchedTask) -> float:
    """r0 = 2 Ts g^2 / C: the weight at which one sample of a tracking error g·dU costs as
    much as the capacitive loss 1/2 C dU^2 of the step dU that removes it (g is the DC
    gain of the tracked signal). Independent of the target."""
    task = _level(task)[0]
    _, _, g = reference(task)
    return 2.0 * task.Ts * g**2 / _capacitance(task)


def default_r_values(task: SwitchedTask, decades: tuple[float, float] = (-2.0, 6.0),
                     num: int = 9) -> np.ndarray:
    """Log-spaced sweep r0·10^decades[0] .. r0·10^decades[1] (one value per decade by
    default), r0 = :func:`natural_r`.

    Why this range: at 1e-2 r0 the tracking term dominates -- the controller is "cheap",
    settles well inside a typical horizon and peaks at several times u_ref (beyond any
    supply); around r0 the peak is comparable to u_ref; from ~1e3 r0 upward the
    capacitive weight wins and the signal no longer reaches its target within a horizon
    of tens of samples (the "expensive" end). With leakage the energies level off there
    (the r-independent ratio 2Ts/(RC), see the module docstring), so further decades
    add nothing.
    """
    return natural_r(task) * np.logspace(decades[0], decades[1], int(num))


# --------------------------------------------------------------------------- results
@dataclass
class LqrResult:
    """One closed-loop LQR simulation (analog input) for weight ``r``."""

    r: float
    K: np.ndarray  # (n+1,), du = -K [x - x_ref; u - u_ref]
    u: np.ndarray  # (steps,) applied voltage, u[0] = initial voltage
    du: np.ndarray  # (steps,) increments u(k+1) - u(k) chosen by the controller
    states: np.ndarray  # (steps+1, n)
    final: dict  # signal name -> value at the last step
    final_error: dict  # signal name of each final row -> value - target
    energies: dict  # energy_measures of u
    peak_u: float
    spectral_radius: float  # of the augmented closed loop Aa - Ba K
    x_ref: np.ndarray
    u_ref: float
    clipped: bool = False
    warnings: tuple = ()  # what a library warned while designing it (pzc.solvers.quiet)


@dataclass
class LqrStudy:
    """A sweep over r, and optionally the on-off sequence priced the same ways."""

    task: str
    rows: list  # list[LqrResult]
    r0: float
    onoff_levels: Optional[np.ndarray] = None
    onoff_u: Optional[np.ndarray] = None
    onoff_energies: Optional[dict] = None
    onoff_final: Optional[dict] = None
    onoff_final_error: Optional[dict] = None
    onoff_automaton_J: Optional[float] = None  # objective along the automaton, if a walk
    signal_names: tuple = field(default_factory=tuple)
    onoff_warnings: tuple = ()  # what a solver library warned about the on-off solve

    def table(self) -> list[dict]:
        """One plain dict per r (JSON-ready), then the on-off row if one was given. Each
        row's ``warnings`` are the structured warnings (``{"source", "message"}``) of the
        computation that made it: the Riccati design for an r, the solve for the on-off row."""
        out = []
        for res in self.rows:
            row = {"controller": "lqr", "r": float(res.r), "r_rel": float(res.r / self.r0),
                   "peak_u_V": float(res.peak_u), "spectral_radius": float(res.spectral_radius)}
            row.update({f"final_error_{k}": float(v) for k, v in res.final_error.items()})
            row.update({k: float(v) for k, v in res.energies.items()})
            row["warnings"] = [dict(w) for w in res.warnings]
            out.append(row)
        if self.onoff_energies is not None:
            row = {"controller": "on-off", "r": None, "r_rel": None,
                   "peak_u_V": float(np.max(np.abs(self.onoff_u))) if len(self.onoff_u) else 0.0,
                   "spectral_radius": None}
            row.update({f"final_error_{k}": float(v) for k, v in self.onoff_final_error.items()})
            row.update({k: float(v) for k, v in self.onoff_energies.items()})
            row["automaton_J"] = self.onoff_automaton_J
            row["warnings"] = [dict(w) for w in self.onoff_warnings]
            out.append(row)
        return out

    def text(self) -> str:
        """The table of :meth:`table` as aligned columns (``pzc lqr``), then one line per
        warning (:meth:`warning_lines`)."""
        rows = self.table()
        keys = [k for k in rows[0] if k not in ("controller", "warnings")]
        lines = ["controller  " + "  ".join(f"{k:>14}" for k in keys)]
        for row in rows:
            cells = [f"{v:>14.4g}" if isinstance(v, (int, float)) else f"{str(v):>14}"
                     for v in (row.get(k) for k in keys)]
            lines.append(f"{row.get('controller', ''):<10}  " + "  ".join(cells))
        return "\n".join(lines + self.warning_lines())

    def warning_lines(self) -> list[str]:
        """``  warning (source) in WHERE: message``, each (source, message) once, WHERE
        naming the rows that raised it (the LQR designs by r, the on-off solve)."""
        from pzc.solvers.quiet import by_step

        merged = by_step([(res.r, res.warnings) for res in self.rows] + [(None, self.onoff_warnings)])
        return [f"  warning ({w['source']}) in {_where(w['steps'])}: {w['message']}" for w in merged]


def _where(rows: Sequence[Optional[float]]) -> str:
    """The rows of a warning as text: the weights r of the LQR designs (None: the on-off solve)."""
    weights = ", ".join(f"{r:.4g}" for r in rows if r is not None)
    parts = ([f"the LQR design at r = {weights}"] if weights else []) + \
        (["the on-off solve"] if None in rows else [])
    return " and ".join(parts)


def lqr_from_file(path, task: Optional[str] = None, r_text: Optional[str] = None) -> LqrStudy:
    """`pzc lqr`: :func:`lqr_sweep` of the spec file's task against its on-off optimum
    (solved by HiGHS), over the weights ``r_text`` (``--r``; bad weights are a usage
    error before the solve) or :func:`default_r_values`."""
    import pzc.pipeline as api
    from pzc.diagnostics import UsageError

    try:
        r_values = parse_r_values(r_text) if r_text else None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    compiled = levels_only(api.build(api.load(path), task))
    sol, levels = api.solve(compiled, "highs")
    return lqr_sweep(compiled.switched, r_values or default_r_values(compiled.switched),
                     onoff_levels=levels, onoff_warnings=sol.info.get("warnings", ()))


def levels_only(compiled):
    """The compiled task, if its circuit has fixed levels: the LQR compares an on-off
    controller, and a charge-recovery circuit with a continuous state has none."""
    if not is_level_task(compiled.switched):
        from pzc.codes import Code
        from pzc.diagnostics import Diagnostic, PzcError

        raise PzcError(Diagnostic(Code.UNSUPPORTED, f"`pzc lqr` compares an on-off controller with "
                                  f"LQR; task '{compiled.task.name}' drives a charge-recovery circuit "
                                  "with a continuous state", compiled.task.span,
                                  expected="a task on a circuit with fixed levels"))
    return compiled


def parse_r_values(text: str) -> list[float]:
    """``pzc lqr --r``: comma-separated weights, each a finite number r > 0: the
    input-change weight R_du = r C/2 must be positive for the Riccati equation.
    Raises ValueError with the message the command prints."""
    values = []
    for item in text.split(","):
        try:
            r = float(item)
        except ValueError:
            raise ValueError(f"--r expects comma-separated numbers, got {item.strip()!r} "
                             f"in {text!r}") from None
        if not (np.isfinite(r) and r > 0):
            raise ValueError(f"--r {text!r}: the LQR weight {item.strip()!r} is not allowed; "
                             "expected a finite number r > 0, e.g. --r 1,10,100")
        values.append(r)
    return values


# --------------------------------------------------------------------------- simulation
def _supply(task: SwitchedTask) -> float:
    if task.supply:
        return float(task.supply)
    v = _voltages(task)
    return float(np.max(np.abs(v))) if v.size else 0.0


def _finals(task: SwitchedTask, x_end: np.ndarray) -> tuple[dict, dict]:
    act = _level(task)[1]
    p = act.plant
    sig = p.S @ x_end
    final = {name: float(sig[i]) for i, name in enumerate(p.signal_names)}
    err = {p.signal_names[fr.signal]: float(sig[fr.signal] - fr.target) for fr in act.final}
    return final, err


def simulate_inputs(task: SwitchedTask, u) -> np.ndarray:
    """States (len(u)+1, n) of x(k+1) = A x(k) + B u(k) from the actuator's x0."""
    act = _level(task)[1]
    p = act.plant
    u = np.asarray(u, dtype=float).ravel()
    X = np.empty((u.size + 1, p.order))
    X[0] = np.asarray(act.x0, dtype=float)
    for k in range(u.size):
        X[k + 1] = p.A @ X[k] + p.B * u[k]
    return X


def lqr_response(task: SwitchedTask, r: float, *, steps: Optional[int] = None,
                 clip: bool = False, u0: float = 0.0) -> LqrResult:
    """Simulate the LQR tracking controller with weight ``r`` from task.x0 and u(0) = u0.

    ``steps`` (default task.steps) may be longer than the task horizon to watch the
    settling; the final values and energies are those of the simulated length. With
    ``clip`` the voltage state is saturated to [0, Vs] (the integrator is the voltage,
    so saturating it is also the anti-windup).
    """
    task, act = _level(task)
    p = act.plant
    N = int(task.steps if steps is None else steps)
    if N < 1:
        raise ValueError(f"LQR simulation needs at least one step, got {N}")
    K = lqr_gain(task, r)
    x_ref, u_ref, _ = reference(task)
    Aa, Ba = augmented(task)
    rho = float(np.max(np.abs(np.linalg.eigvals(Aa - Ba @ K[None, :]))))
    Vs = _supply(task)
    n = p.order
    X = np.empty((N + 1, n))
    X[0] = np.asarray(act.x0, dtype=float)
    u = np.empty(N)
    du = np.empty(N)
    uk = float(u0)
    for k in range(N):
        u[k] = uk
        z = np.concatenate((X[k] - x_ref, [uk - u_ref]))
        step = -float(K @ z)
        X[k + 1] = p.A @ X[k] + p.B * uk
        nxt = uk + step
        if clip:
            nxt = min(max(nxt, 0.0), Vs)
        du[k] = nxt - uk
        uk = nxt
    final, err = _finals(task, X[-1])
    energies = energy_measures(u, _capacitance(task), act.leakage, Vs, p.Ts, u_prev=0.0)
    return LqrResult(r=float(r), K=K, u=u, du=du, states=X, final=final, final_error=err,
                     energies=energies, peak_u=float(np.max(np.abs(u))), spectral_radius=rho,
                     x_ref=x_ref, u_ref=u_ref, clipped=bool(clip))


def automaton_energy(task: SwitchedTask, levels) -> Optional[float]:
    """The on-off sequence's energy recounted on the automaton (edge supply energy +
    holds), or None if a step is not an edge: the same count pzc reports."""
    task = _level(task)[0]
    levels = np.asarray(levels, dtype=int).ravel()
    return float(task.sequence_cost(levels)["energy_J"]) if task.legal(levels) else None


def quiet_response(task: SwitchedTask, r: float, **options) -> LqrResult:
    """:func:`lqr_response` with what scipy or numpy warn meanwhile (an ill-conditioned
    Riccati solve, an overflow) off the terminal and in the result's ``warnings``
    (:func:`pzc.solvers.quiet.solver_output_captured`; ``-v`` shows them instead)."""
    from pzc.solvers.quiet import solver_output_captured

    with solver_output_captured() as warned:
        res = lqr_response(task, r, **options)
    res.warnings = tuple(warned)
    return res


def lqr_sweep(task: SwitchedTask, r_values: Optional[Sequence[float]] = None,
              onoff_levels: Optional[np.ndarray] = None, *, clip: bool = False,
              steps: Optional[int] = None, onoff_warnings: Sequence[dict] = ()) -> LqrStudy:
    """LQR responses for each r (default :func:`default_r_values`) and, when an on-off
    level-index sequence is given, its voltages priced by the same energy measures;
    ``onoff_warnings`` are the structured warnings of the solve that found it
    (``Solution.info["warnings"]``), reported on the on-off row."""
    task, act = _level(task)
    r_values = default_r_values(task) if r_values is None else np.asarray(r_values, dtype=float)
    rows = [quiet_response(task, float(r), steps=steps, clip=clip) for r in r_values]
    study = LqrStudy(task=task.name, rows=rows, r0=natural_r(task),
                     signal_names=tuple(act.plant.signal_names),
                     onoff_warnings=tuple(dict(w) for w in onoff_warnings))
    if onoff_levels is not None:
        lv = np.asarray(onoff_levels, dtype=int).ravel()
        if lv.size and (lv.min() < 0 or lv.max() >= len(task.modes)):
            raise ValueError(f"on-off sequence has level indices outside 0..{len(task.modes) - 1}")
        volts = _voltages(task)[lv]
        v_prev = float(task.c0[act.node])
        study.onoff_levels = lv
        study.onoff_u = volts
        study.onoff_energies = energy_measures(volts, _capacitance(task), act.leakage,
                                               _supply(task), task.Ts, u_prev=v_prev)
        study.onoff_final, study.onoff_final_error = _finals(task, simulate_inputs(task, volts)[-1])
        study.onoff_automaton_J = automaton_energy(task, lv)
    return study

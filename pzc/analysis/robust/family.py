"""The uncertain systems of a robust task: the parameter box and a fixed input's finals.

A task's actuators may give ranges on inertia, damping, stiffness and gain (thesis
2.5.1). Their product is the box Δ of eq 2.13. :class:`Family` answers the one question
the robust algorithm (``pzc.analysis.robust``) asks over and over: where do the final
signals of a *given* input sequence land on the system with parameters θ, and by how
much do they miss the boxes (in units of each box's half-width)?
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pzc.analysis.simulate import recursion
from pzc.semantic import model
from pzc.task.discretize import plant_for, zoh
from pzc.task.from_levels import initial_state
from pzc.task.plant import DiscretePlant, FinalRow

#: a final signal this far past its box edge (relative to the half-width) counts as
#: outside: the MILP's own feasibility tolerance is about 1e-6 of a row
VIOLATION_TOL = 1e-6


@dataclass(frozen=True)
class Uncertain:
    """One uncertain field of one actuator."""

    actuator: str
    field: str
    lo: float
    hi: float
    nominal: float

    @property
    def label(self) -> str:
        return f"{self.actuator}.{self.field}"


@dataclass(frozen=True)
class ParameterBox:
    """The product of the task's ranges; points θ in SI units, one entry per Uncertain."""

    params: tuple[Uncertain, ...]

    @property
    def lo(self) -> np.ndarray:
        return np.array([p.lo for p in self.params])

    @property
    def hi(self) -> np.ndarray:
        return np.array([p.hi for p in self.params])

    @property
    def nominal(self) -> np.ndarray:
        return np.array([p.nominal for p in self.params])

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n points drawn uniformly from the box, shape (n, p)."""
        return self.lo + rng.random((n, len(self.params))) * (self.hi - self.lo)

    def corners(self) -> np.ndarray:
        """All 2^p corners (p is small: at most four fields per actuator)."""
        p = len(self.params)
        bits = (np.arange(2 ** p)[:, None] >> np.arange(p)) & 1
        return np.where(bits == 1, self.hi, self.lo)

    def describe(self, theta: np.ndarray) -> dict:
        """{actuator.field: value, ...} and the relative deviation from nominal."""
        return {p.label: {"value": float(t), "relative": float(t / p.nominal - 1.0) if p.nominal else 0.0}
                for p, t in zip(self.params, theta)}


def parameter_box(spec: model.Spec, task: model.Task) -> ParameterBox:
    """The ranges of every actuator the task drives (its first actuator when it names one)."""
    names = [d.actuator for d in task.drives] or [task.actuator]
    params = [Uncertain(name, r.field, r.lo, r.hi, r.nominal)
              for name in dict.fromkeys(names)
              for r in getattr(spec.actuators[name], "ranges", ())]
    return ParameterBox(tuple(params))


def perturbed(act: model.Actuator, box: ParameterBox, theta: np.ndarray) -> model.Actuator:
    """The actuator with its uncertain fields set to θ (the others stay nominal)."""
    values = {p.field: float(t) for p, t in zip(box.params, theta) if p.actuator == act.name}
    return replace(act, **values) if values else act


@dataclass(frozen=True)
class Load:
    """One actuator of the task: what its final lines ask of it."""

    actuator: model.Actuator
    start: tuple  # model.StartValue of this actuator
    rows: tuple[FinalRow, ...]  # final lines with a finite tolerance


class Family:
    """Final signals of fixed inputs on any system of the box, for many systems at once.

    The plants of a batch of parameter points are discretised together (eq 2.3 by the
    eigen-decomposition of each 2x2 continuous model, vectorised; scipy's expm where the
    eigenvectors are ill-conditioned), so a Monte-Carlo check of a few thousand
    systems costs milliseconds, not seconds.
    """

    def __init__(self, spec: model.Spec, task: model.Task, box: ParameterBox, loads: tuple[Load, ...]):
        self.spec, self.task, self.box, self.loads = spec, task, box, loads
        self.N, self.Ts = task.steps, task.sample

    def plants(self, theta: np.ndarray) -> list[tuple[DiscretePlant, np.ndarray]]:
        """(plant, x0) per load on the system θ (for the integer problem's extra rows)."""
        out = []
        for load in self.loads:
            plant = plant_for(perturbed(load.actuator, self.box, theta), self.Ts)
            out.append((plant, initial_state(plant, load.start)))
        return out

    def batch(self, thetas: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Per load (A (n,k,k), B (n,k), S (m,k), x0 (k,)) for the n systems ``thetas``."""
        out = []
        for load in self.loads:
            nominal = plant_for(load.actuator, self.Ts)
            x0 = initial_state(nominal, load.start)
            mine = [i for i, p in enumerate(self.box.params) if p.actuator == load.actuator.name]
            if not mine or not isinstance(load.actuator, model.PhysicalActuator):
                n = len(thetas)
                out.append((np.broadcast_to(nominal.A, (n,) + nominal.A.shape),
                            np.broadcast_to(nominal.B, (n,) + nominal.B.shape), nominal.S, x0))
                continue
            A, B = batch_zoh(*physical_batch(load.actuator, self.box, thetas), self.Ts)
            out.append((A, B, nominal.S, x0))
        return out

    def errors_batch(self, thetas: np.ndarray, inputs: list[np.ndarray]) -> np.ndarray:
        """(n, rows): (s_i(N) - target_i) / tol_i for every row of every load."""
        thetas = np.atleast_2d(thetas)
        cols = []
        for (A, B, S, x0), load, u in zip(self.batch(thetas), self.loads, inputs):
            x = np.broadcast_to(x0, (len(thetas), x0.size)).astype(float)
            for uk in u:
                x = np.einsum("nij,nj->ni", A, x) + B * uk
            s = x @ S.T
            cols += [(s[:, r.signal] - r.target) / r.tolerance for r in load.rows]
        return np.stack(cols, axis=1) if cols else np.zeros((len(thetas), 0))

    def errors(self, theta: np.ndarray, inputs: list[np.ndarray]) -> np.ndarray:
        return self.errors_batch(np.asarray(theta)[None, :], inputs)[0]

    def violations(self, thetas: np.ndarray, inputs: list[np.ndarray]) -> np.ndarray:
        """max_i |e_i| per system: 1 is the edge of the boxes."""
        e = self.errors_batch(thetas, inputs)
        return np.max(np.abs(e), axis=1) if e.shape[1] else np.zeros(len(e))

    def violation(self, theta: np.ndarray, inputs: list[np.ndarray]) -> float:
        return float(self.violations(np.asarray(theta)[None, :], inputs)[0])

    def trajectories(self, theta: np.ndarray, inputs: list[np.ndarray]) -> list[np.ndarray]:
        """Signals at steps 0..N per load, shape (N+1, m), for the plots."""
        return [recursion(plant, x0, u) @ plant.S.T for (plant, x0), u in zip(self.plants(theta), inputs)]


def physical_batch(act: model.PhysicalActuator, box: ParameterBox, thetas: np.ndarray):
    """Continuous eq 2.2 models (Ac (n,2,2), Bc (n,2)) with the uncertain fields from θ."""
    n = len(thetas)
    values = {f: np.full(n, getattr(act, f)) for f in ("inertia", "damping", "stiffness", "gain")}
    for i, p in enumerate(box.params):
        if p.actuator == act.name:
            values[p.field] = thetas[:, i]
    J, b, k, G = (values[f] for f in ("inertia", "damping", "stiffness", "gain"))
    Ac = np.zeros((n, 2, 2))
    Ac[:, 0, 1], Ac[:, 1, 0], Ac[:, 1, 1] = 1.0, -k / J, -b / J
    Bc = np.zeros((n, 2))
    Bc[:, 1] = G / J
    return Ac, Bc


def batch_zoh(Ac: np.ndarray, Bc: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq 2.3 for a batch: A = V e^(ΛT) V⁻¹, B = V diag((e^(λT) - 1)/λ) V⁻¹ Bc."""
    w, V = np.linalg.eig(Ac)
    good = np.linalg.cond(V) < 1e8
    ew = np.exp(w * Ts)
    small = np.abs(w * Ts) < 1e-8
    phi = np.where(small, Ts, (ew - 1.0) / np.where(small, 1.0, w))
    Vinv = np.linalg.inv(np.where(good[:, None, None], V, np.eye(V.shape[1])))
    A = np.einsum("nij,nj,njk->nik", V, ew, Vinv).real
    B = np.einsum("nij,nj,njk,nk->ni", V, phi, Vinv, Bc).real
    for i in np.flatnonzero(~good):  # (near-)repeated eigenvalues: scipy's expm
        A[i], B[i] = zoh(Ac[i], Bc[i], Ts)
    return A, B


def family_for(spec: model.Spec, task: model.Task) -> Family:
    """The Family of a task; each load's rows are its final lines with finite tolerance."""
    box = parameter_box(spec, task)
    names = [d.actuator for d in task.drives] or [task.actuator]
    loads = []
    for i, name in enumerate(dict.fromkeys(names)):
        act = spec.actuators[name]
        own = "" if i == 0 else name
        plant = plant_for(act, task.sample)
        start = tuple(s for s in task.start if s.owner in (own, name))
        rows = tuple(FinalRow(plant.signal_index(f.signal), f.target, f.tolerance, f.span)
                     for f in task.final if f.owner in (own, name) and np.isfinite(f.tolerance))
        loads.append(Load(act, start, rows))
    return Family(spec, task, box, tuple(loads))

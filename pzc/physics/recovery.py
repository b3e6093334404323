"""Charge-recovery circuit physics (thesis chapter III, eqs 3.3-3.11).

Two capacitors (C1 at voltage a, C2 at voltage b, a > b) are joined through an
inductor L, a series resistance R and a diode. Until the diode blocks, the differential
voltage d = a - b obeys L d'' + R d' + d / Ceq = V_D / Ceq with the series capacitance
Ceq = C1·C2 / (C1 + C2) (eq 3.4 has Ceq = C/2 for equal capacitances). The diode stops
the current at the first overshoot, t = π/β, where (eq 3.6)

    d1 = V_D·(1 + μ) - μ·d0,      μ = exp(-α π / β),
    α = R / (2 L),                β = sqrt(1 / (L·Ceq) - α²).

Charge conservation C1·a + C2·b = C1·a1 + C2·b1 (eq 3.7, generalised) then gives

    a1 = (C1·a + C2·b + C2·d1) / (C1 + C2),      b1 = a1 - d1,

which for C1 = C2 reduces exactly to eqs 3.8-3.9 and, with V_D = 0, to eqs 3.10-3.11.
Everything here is affine in (a, b), which is what lets the compiler treat a recovery
step as one mode of a switch automaton.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class NotUnderdamped(ValueError):
    """The RLC loop does not ring (R² ≥ 4L/Ceq): no overshoot, no partial recovery."""


@dataclass(frozen=True)
class RecoveryLoop:
    """The inductor loop between two capacitances; all values SI."""

    inductance: float  # H
    resistance: float  # Ohm (series + diode resistance)
    c1: float  # F, the capacitance the charge leaves
    c2: float  # F, the capacitance the charge goes to
    diode_drop: float = 0.0  # V

    @property
    def series_capacitance(self) -> float:
        return self.c1 * self.c2 / (self.c1 + self.c2)

    @property
    def alpha(self) -> float:
        return self.resistance / (2.0 * self.inductance)

    @property
    def beta(self) -> float:
        disc = 1.0 / (self.inductance * self.series_capacitance) - self.alpha**2
        if disc <= 0.0:
            raise NotUnderdamped(
                f"R = {self.resistance:g} Ohm is too large for L = {self.inductance:g} H and "
                f"Ceq = {self.series_capacitance:g} F: the loop is not underdamped "
                f"(needs R < {2 * math.sqrt(self.inductance / self.series_capacitance):g} Ohm)")
        return math.sqrt(disc)

    @property
    def mu(self) -> float:
        """Recovery factor μ = exp(-απ/β) (eq 3.6)."""
        return math.exp(-self.alpha * math.pi / self.beta)

    @property
    def transfer_time(self) -> float:
        """Duration of one exchange, π/β (the diode blocks at the first overshoot)."""
        return math.pi / self.beta

    def affine(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) with (a1, b1) = A @ (a, b) + b for a ≥ b + V_D (eqs 3.6-3.9 generalised)."""
        c1, c2, mu, vd = self.c1, self.c2, self.mu, self.diode_drop
        s = c1 + c2
        # d1 = vd(1+mu) - mu (a - b);  a1 = (c1 a + c2 b + c2 d1) / s;  b1 = a1 - d1
        a1 = np.array([(c1 - c2 * mu) / s, (c2 + c2 * mu) / s])
        d1 = np.array([-mu, mu])
        b1 = a1 - d1
        const_d = vd * (1.0 + mu)
        A = np.vstack([a1, b1])
        b = np.array([c2 * const_d / s, c2 * const_d / s - const_d])
        return A, b

    def exchange(self, a: float, b: float) -> tuple[float, float]:
        """Voltages after one exchange from the capacitance at ``a`` into the one at ``b``.

        Nothing flows unless a - b exceeds the diode drop."""
        if a - b <= self.diode_drop:
            return a, b
        A, c = self.affine()
        out = A @ np.array([a, b]) + c
        return float(out[0]), float(out[1])


def fixed_levels(loop: RecoveryLoop, v_max: float) -> dict:
    """The Case-1 levels of Fig 3.3: charged to ``v_max`` with an empty storage, the
    actuator transfers to the storage (intermediate 1) and takes the charge back
    (intermediate 2). Returns actuator and storage voltage after each action."""
    u1, s1 = loop.exchange(v_max, 0.0)
    back = RecoveryLoop(loop.inductance, loop.resistance, loop.c2, loop.c1, loop.diode_drop)
    s2, u2 = back.exchange(s1, u1)
    return {"transfer": (u1, s1), "return": (u2, s2)}

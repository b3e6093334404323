"""Charge sharing from a storage capacitor into the actuator (thesis ch. I and 5.1, 5.4).

Each actuator charging connects the *discharged* actuator (capacitance ``Ca``) to the
storage capacitor (``Cs``, voltage ``V``). Ideal charge conservation gives the common
voltage after the connection::

    V' = V * Cs / (Cs + Ca)

The storage keeps ``1/2 Cs V'^2``; the actuator receives ``1/2 Ca V'^2``; the rest of
the storage's energy drop, ``1/2 Cs Ca V^2 / (Cs + Ca)``, is dissipated in the charge
sharing itself (the classical 50 % loss of capacitor-to-capacitor charging).

A switching loss ``E_loss`` per charging (thesis 5.3: "Switching losses upon charging
and discharging of the actuator are assumed to be 600 nJ") is taken from the storage
energy after the sharing: ``1/2 Cs V''^2 = 1/2 Cs V'^2 - E_loss``.

The thesis quotes "approximately 20 times" (ch. I) and "17 times" (5.4) for 1 uF, 1 nF
and 19 V -> 18 V. The ideal count is about 54; with the 600 nJ loss it is about 20. No
parameter the thesis states gives 17 (see docs/power.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class StorageStep:
    """One charging of the discharged actuator from the storage capacitor (SI units)."""

    v_before: float          # storage voltage before the connection, V
    v_after: float           # storage voltage after sharing and switching loss, V
    actuator_voltage: float  # actuator voltage after the sharing, V
    delivered: float         # energy stored in the actuator, 1/2 Ca V'^2, J
    sharing_loss: float      # energy dissipated by the charge sharing, J
    switching_loss: float    # switching loss taken from the storage, J

    @property
    def storage_energy_used(self) -> float:
        return self.delivered + self.sharing_loss + self.switching_loss


@dataclass(frozen=True)
class StorageBudget:
    """Chargings a storage capacitor gives while its voltage drops from v_max to v_min."""

    cs: float
    ca: float
    v_max: float
    v_min: float
    switching_loss: float
    chargings: int                 # whole chargings that leave the storage >= v_min
    chargings_continuous: float    # same count, interpolated within the last step
    steps: tuple[StorageStep, ...]

    @property
    def energy_available(self) -> float:
        """Storage energy between the two voltages, 1/2 Cs (v_max^2 - v_min^2)."""
        return storage_energy(self.cs, self.v_max) - storage_energy(self.cs, self.v_min)

    @property
    def energy_used(self) -> float:
        """Storage energy drawn by the whole chargings."""
        return sum(s.storage_energy_used for s in self.steps)

    @property
    def energy_delivered(self) -> float:
        return sum(s.delivered for s in self.steps)

    @property
    def delivered_per_charging(self) -> float:
        return self.energy_delivered / self.chargings if self.chargings else 0.0

    @property
    def used_per_charging(self) -> float:
        return self.energy_used / self.chargings if self.chargings else 0.0

    @property
    def v_end(self) -> float:
        return self.steps[-1].v_after if self.steps else self.v_max


def storage_energy(c: float, v: float) -> float:
    return 0.5 * c * v * v


def charge_actuator(cs: float, ca: float, v: float, switching_loss: float = 0.0) -> StorageStep:
    """One charging: ideal charge sharing, then the switching loss from the storage.

    Raises ValueError when the storage cannot pay the switching loss.
    """
    _check_positive(cs=cs, ca=ca)
    if switching_loss < 0:
        raise ValueError("switching loss must be >= 0")
    v_shared = v * cs / (cs + ca)                     # charge conservation
    e_left = storage_energy(cs, v_shared) - switching_loss
    if e_left < 0:
        raise ValueError("storage energy below the switching loss")
    delivered = storage_energy(ca, v_shared)
    sharing = storage_energy(cs, v) - storage_energy(cs, v_shared) - delivered
    return StorageStep(v, math.sqrt(2 * e_left / cs), v_shared, delivered, sharing,
                       switching_loss)


def count_chargings(cs: float, ca: float, v_max: float, v_min: float,
                    switching_loss: float = 0.0, max_steps: int = 10_000_000) -> StorageBudget:
    """Charge the discharged actuator repeatedly until the next charging would leave the
    storage below ``v_min``. The continuous count interpolates the last (partial) step in
    storage energy, so that it is comparable with a plain energy ratio."""
    if not v_max > v_min >= 0:
        raise ValueError("need v_max > v_min >= 0")
    steps: list[StorageStep] = []
    v = v_max
    while len(steps) < max_steps:
        try:
            step = charge_actuator(cs, ca, v, switching_loss)
        except ValueError:  # the storage cannot pay the next charging's switching loss
            return StorageBudget(cs, ca, v_max, v_min, switching_loss, len(steps),
                                 float(len(steps)), tuple(steps))
        if step.v_after < v_min:
            frac = ((storage_energy(cs, v) - storage_energy(cs, v_min))
                    / step.storage_energy_used)
            return StorageBudget(cs, ca, v_max, v_min, switching_loss, len(steps),
                                 len(steps) + frac, tuple(steps))
        steps.append(step)
        v = step.v_after
    raise ValueError("storage never drops below v_min (or max_steps reached)")


def count_fixed_draw(cs: float, v_max: float, v_min: float, energy_per_charging: float
                     ) -> tuple[int, float]:
    """(whole, continuous) chargings when each charging draws a fixed energy from the
    storage, whatever its voltage: the reading in which the thesis's 600 nJ per switching
    is the *whole* cost of a charging. Only an energy ratio; no charge sharing."""
    if not energy_per_charging > 0:
        raise ValueError("energy per charging must be > 0")
    ratio = (storage_energy(cs, v_max) - storage_energy(cs, v_min)) / energy_per_charging
    return math.floor(ratio + 1e-12), ratio


def ideal_chargings(cs: float, ca: float, v_max: float, v_min: float) -> float:
    """Closed form without switching loss: v_max (Cs/(Cs+Ca))^n = v_min."""
    _check_positive(cs=cs, ca=ca)
    return math.log(v_max / v_min) / math.log((cs + ca) / cs)


def _check_positive(**values: float) -> None:
    for name, x in values.items():
        if not x > 0:
            raise ValueError(f"{name} must be > 0, got {x}")

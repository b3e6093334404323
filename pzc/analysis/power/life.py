"""Battery-life estimate of thesis 5.4: chargings, steps and walking distance per battery.

Thesis: "a thin-film Li-ion battery of weight 10 mg with an energy density of
200 W.hr/kg can power over 10^6 chargings of the actuator ... over 300,000 steps ...
1 mm per step ... over 300 m". The chain is::

    chargings = energy_density * mass * eta / E_charging
    steps     = chargings / chargings_per_step
    distance  = steps * step_length

The thesis states the battery, and (elsewhere in chapter V) the 600 nJ switching loss
and the ~20 % converter efficiency; it does not state E_charging or chargings per step.
The assumptions that make its figures come out are the defaults of
:func:`thesis_life_estimate` (see docs/power.md):

* E_charging = the storage energy one charging draws near 18-19 V, charge sharing
  into 1 nF plus the 600 nJ switching loss (~0.943 uJ, from
  :func:`~pzc.analysis.power.storage.count_chargings`);
* eta = 0.20, the boost converter of 5.4;
* 3 chargings per step: a tripod gait moves three legs per step (Fig 5.8), each by a
  single switching ("final angles that can be reached with a single switching", 5.2).
"""
from __future__ import annotations

from dataclasses import dataclass

from .storage import count_chargings

WH = 3600.0  # J per W.h


@dataclass(frozen=True)
class LifeEstimate:
    battery_energy: float          # J, energy density * mass
    usable_energy: float           # J after the converter
    energy_per_charging: float     # J drawn from the storage per actuator charging
    chargings: float
    chargings_per_step: float
    steps: float
    step_length: float             # m
    distance: float                # m


def life_estimate(mass: float, wh_per_kg: float, energy_per_charging: float,
                  efficiency: float = 0.20, chargings_per_step: float = 3.0,
                  step_length: float = 1e-3) -> LifeEstimate:
    if not (mass > 0 and wh_per_kg > 0 and energy_per_charging > 0 and chargings_per_step > 0):
        raise ValueError("mass, energy density, energy per charging, chargings per step > 0")
    if not 0 < efficiency <= 1:
        raise ValueError("efficiency must be in (0, 1]")
    e_batt = wh_per_kg * WH * mass
    usable = e_batt * efficiency
    chargings = usable / energy_per_charging
    steps = chargings / chargings_per_step
    return LifeEstimate(e_batt, usable, energy_per_charging, chargings, chargings_per_step,
                        steps, step_length, steps * step_length)


def storage_energy_per_charging(cs: float = 1e-6, ca: float = 1e-9, v_max: float = 19.0,
                                v_min: float = 18.0, switching_loss: float = 600e-9) -> float:
    """Mean storage energy drawn per whole charging over the window (module storage)."""
    return count_chargings(cs, ca, v_max, v_min, switching_loss).used_per_charging


def thesis_life_estimate(**overrides) -> LifeEstimate:
    """10 mg, 200 W.h/kg (thesis 5.4) with the stated assumptions; any keyword of
    :func:`life_estimate` may be overridden."""
    kw = dict(mass=10e-6, wh_per_kg=200.0, energy_per_charging=storage_energy_per_charging(),
              efficiency=0.20, chargings_per_step=3.0, step_length=1e-3)
    kw.update(overrides)
    return life_estimate(**kw)

"""Micro-battery behind a boost converter recharging the storage capacitor (thesis 5.4).

The thesis modelled a Cymbet EnerChip CBC050 in Virtual Test Bed and reports that the
1 uF storage capacitor is recharged from 18 V to 19 V in about 0.24 ms through a boost
converter of about 20 % efficiency, giving 17 chargings per 0.24 ms, "over 70800 Hz".
This module replaces the simulation with a power-limited model::

    t_recharge = 1/2 Cs (V1^2 - V0^2) / P_out,   P_out = eta * P_battery

where ``P_battery`` is either a stated power or the battery's maximum power into a
matched load, ``V^2 / (4 R_int)`` (a Thevenin source). Inverting the thesis's 0.24 ms
gives the implied battery power (about 385 mW); :func:`plausibility` returns warnings
when a requested or implied power exceeds what the battery model can deliver.

The thesis states no current, power or internal resistance for the CBC050. Public
data give 50 uAh at 3.8 V nominal; its internal resistance is *not* stated here or in
the thesis, so :data:`CBC050` carries an assumed 1 kOhm (thin-film solid-state cells
are kOhm-class) and every result that depends on it says so.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .storage import storage_energy

MAH = 3.6  # coulomb per mAh


@dataclass(frozen=True)
class MicroBattery:
    """A battery as a voltage source with internal resistance (SI units)."""

    voltage: float                 # V, open-circuit (nominal)
    capacity_c: float              # C, charge capacity
    r_internal: float              # Ohm
    name: str = "battery"
    assumptions: tuple[str, ...] = field(default=())

    @classmethod
    def from_mah(cls, voltage: float, mah: float, r_internal: float, **kw) -> "MicroBattery":
        return cls(voltage, mah * MAH, r_internal, **kw)

    @classmethod
    def from_energy_density(cls, voltage: float, wh_per_kg: float, mass_kg: float,
                            r_internal: float, **kw) -> "MicroBattery":
        return cls(voltage, wh_per_kg * 3600.0 * mass_kg / voltage, r_internal, **kw)

    @property
    def energy(self) -> float:
        """J, capacity times nominal voltage."""
        return self.capacity_c * self.voltage

    @property
    def max_power(self) -> float:
        """W, into a matched load: V^2 / (4 R_int)."""
        return self.voltage ** 2 / (4.0 * self.r_internal)


CBC050 = MicroBattery.from_mah(
    3.8, 0.050, 1e3, name="Cymbet EnerChip CBC050",
    assumptions=("50 uAh at 3.8 V nominal (public data; the thesis states neither)",
                 "internal resistance 1 kOhm: assumed, not stated by the thesis"))


@dataclass(frozen=True)
class BoostRecharge:
    """Storage recharge through the boost converter and the resulting switching rate."""

    battery: MicroBattery
    efficiency: float
    battery_power: float           # W drawn from the battery
    output_power: float            # W into the storage capacitor
    energy: float                  # J into the storage per recharge
    recharge_time: float           # s
    chargings: float               # actuator chargings per storage window
    warnings: tuple[str, ...]

    @property
    def frequency(self) -> float:
        return self.chargings / self.recharge_time

    @property
    def recharges_per_battery(self) -> float:
        """Full windows the battery's energy pays for, at the converter efficiency."""
        return self.battery.energy * self.efficiency / self.energy


def window_energy(cs: float, v0: float, v1: float) -> float:
    return storage_energy(cs, v1) - storage_energy(cs, v0)


def boost_recharge(battery: MicroBattery, chargings: float, cs: float = 1e-6,
                   v0: float = 18.0, v1: float = 19.0, efficiency: float = 0.20,
                   battery_power: float | None = None) -> BoostRecharge:
    """Recharge time of ``cs`` from ``v0`` to ``v1``. ``battery_power`` defaults to the
    battery's maximum power; a stated power above it is kept but warned about."""
    if not 0 < efficiency <= 1:
        raise ValueError("efficiency must be in (0, 1]")
    p_batt = battery.max_power if battery_power is None else battery_power
    e = window_energy(cs, v0, v1)
    p_out = efficiency * p_batt
    return BoostRecharge(battery, efficiency, p_batt, p_out, e, e / p_out, chargings,
                         tuple(power_warnings(battery, p_batt)))


def implied_battery_power(recharge_time: float, cs: float = 1e-6, v0: float = 18.0,
                          v1: float = 19.0, efficiency: float = 0.20) -> float:
    """Battery power a recharge time implies: 1/2 Cs (V1^2 - V0^2) / t / eta."""
    return window_energy(cs, v0, v1) / recharge_time / efficiency


def power_warnings(battery: MicroBattery, power: float) -> list[str]:
    """Warnings when ``power`` exceeds the battery model's matched-load maximum."""
    if power <= battery.max_power:
        return []
    current = _current_for_power(battery, power)
    msg = (f"{battery.name}: {power * 1e3:.4g} mW exceeds the model's maximum "
           f"{battery.max_power * 1e3:.4g} mW (V^2/4R_int = {battery.voltage:g}^2/"
           f"(4*{battery.r_internal:g} Ohm)); at least {current * 1e3:.4g} mA, "
           f"{current * 3600 / battery.capacity_c:.4g} C-rate; needs R_int <= "
           f"{battery.voltage ** 2 / (4 * power):.4g} Ohm")
    return [msg] + [f"assumption: {a}" for a in battery.assumptions]


def _current_for_power(battery: MicroBattery, power: float) -> float:
    """Smallest current delivering ``power`` from an ideal source at its nominal voltage
    (a lower bound; the internal resistance only raises it)."""
    return power / battery.voltage


def plausibility(recharge_time: float, battery: MicroBattery = CBC050, **kw) -> list[str]:
    """Warnings for the battery power a quoted recharge time implies (thesis 5.4)."""
    return power_warnings(battery, implied_battery_power(recharge_time, **kw))

"""Available switching frequency from the solar cell alone (thesis 5.1, 5.3, Figs 5.6, 5.7).

Reading of the thesis's "maximum switching frequency" used here (the thesis obtained
its numbers from Virtual Test Bed simulations, which this stated model replaces): the
solar array, connected directly to a storage capacitor, recharges it from Vs_min to
Vs_max in ::

    t_recharge = integral_{Vs_min}^{Vs_max} Cs / I_pv(V) dV        (dV/dt = I_pv(V)/Cs)

while the other storage capacitor of the pair (Fig 5.1) charges the actuator as it drops
from Vs_max to Vs_min (:func:`~pzc.analysis.power.storage.count_chargings`, with the
600 nJ switching loss). Since the two capacitors alternate, the sustained rate is ::

    f = chargings / t_recharge.

``swap_loss`` (default 0) is an optional energy lost each time a storage capacitor is
swapped between source and actuator; it is taken from the charging capacitor's window
and models the thesis's remark that a narrow window means frequent swapping "hence
high switching losses". Whole chargings are counted by default, which also makes very
narrow windows give few (or no) chargings.

A window whose top is not below the array's open-circuit voltage at that light is
never reached (the array's current falls to zero first): its recharge time is
infinite and the solar-only frequency 0 (:attr:`SolarWindow.reachable` is False).

Two readings of the cost of one charging (``draw``):

* ``"sharing"`` (default): charge sharing from Cs into the discharged Ca plus the
  switching loss (about 0.94 uJ per charging near 19 V with 600 nJ). 200 lux,
  18.2-19.6 V: about 15.4 chargings/s.
* ``"fixed"``: the switching loss is the whole energy a charging draws from the
  storage. 200 lux, 18.2-19.6 V: about 25.2 chargings/s, close to the thesis's 24.78
  (Virtual Test Bed) and to P_mpp / 600 nJ.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .solar import SolarArray, mpp
from .storage import count_chargings, count_fixed_draw, storage_energy

THESIS_SWITCHING_LOSS = 600e-9   # J per actuator charging (thesis 5.3)


@dataclass(frozen=True)
class SolarWindow:
    """The solar-only budget for one storage window at one light level."""

    lux: float
    vs_min: float
    vs_max: float
    recharge_time: float         # s, Vs_min -> Vs_max from the array alone (inf: never)
    chargings: int               # whole actuator chargings, Vs_max -> Vs_min
    chargings_continuous: float
    harvested: float             # J delivered by the array into Cs over the recharge

    @property
    def reachable(self) -> bool:
        """False when the array alone cannot charge the storage to the window's top."""
        return math.isfinite(self.recharge_time)

    @property
    def frequency(self) -> float:
        """Whole chargings per second."""
        return self.chargings / self.recharge_time

    @property
    def frequency_continuous(self) -> float:
        return self.chargings_continuous / self.recharge_time

    @property
    def average_power(self) -> float:
        return self.harvested / self.recharge_time


def recharge_time(array: SolarArray, lux: float, cs: float, v_from: float, v_to: float) -> float:
    """Time for the array alone to charge ``cs`` from ``v_from`` to ``v_to``.

    Raises ValueError when ``v_to`` is at or beyond the open-circuit voltage (the
    current reaches zero and the capacitor never gets there).
    """
    if not v_to > v_from >= 0:
        raise ValueError("need v_to > v_from >= 0")
    if v_to >= array.open_circuit_voltage(lux):
        raise ValueError(f"{v_to} V is not below the open-circuit voltage at {lux} lux")
    from scipy.integrate import quad

    t, _ = quad(lambda v: cs / array.current(v, lux), v_from, v_to, epsabs=0.0, epsrel=1e-10)
    return t


def solar_window(array: SolarArray, lux: float, vs_min: float, vs_max: float,
                 cs: float = 1e-6, ca: float = 1e-9,
                 switching_loss: float = THESIS_SWITCHING_LOSS,
                 swap_loss: float = 0.0, draw: str = "sharing") -> SolarWindow:
    """Recharge time, chargings and frequency of one window (see the module docstring);
    a window at or above the open-circuit voltage gives an infinite recharge time."""
    if vs_max < array.open_circuit_voltage(lux):
        t = recharge_time(array, lux, cs, vs_min, vs_max)
    else:
        t = math.inf
    harvested = _harvest(cs, vs_min, vs_max)
    v_top = _after_swap(cs, vs_max, swap_loss)
    if v_top <= vs_min:
        return SolarWindow(lux, vs_min, vs_max, t, 0, 0.0, harvested)
    if draw == "sharing":
        budget = count_chargings(cs, ca, v_top, vs_min, switching_loss)
        n, nc = budget.chargings, budget.chargings_continuous
    elif draw == "fixed":
        n, nc = count_fixed_draw(cs, v_top, vs_min, switching_loss)
    else:
        raise ValueError(f"draw must be 'sharing' or 'fixed', got {draw!r}")
    return SolarWindow(lux, vs_min, vs_max, t, n, nc, harvested)


def _after_swap(cs: float, v: float, swap_loss: float) -> float:
    e = storage_energy(cs, v) - swap_loss
    return float(np.sqrt(2 * e / cs)) if e > 0 else 0.0


def _harvest(cs: float, v0: float, v1: float) -> float:
    return storage_energy(cs, v1) - storage_energy(cs, v0)


@dataclass(frozen=True)
class FrequencyCurve:
    """Frequency vs window half-width dV about the MPP at one light level (Fig 5.6)."""

    lux: float
    v_mpp: float
    half_widths: np.ndarray
    frequency: np.ndarray            # whole chargings per s (nan where infeasible)
    frequency_continuous: np.ndarray

    def best(self) -> tuple[float, float]:
        """(dV, frequency) at the maximum of the whole-charging curve."""
        k = int(np.nanargmax(self.frequency))
        return float(self.half_widths[k]), float(self.frequency[k])


def frequency_vs_half_width(array: SolarArray, lux: float, half_widths, **kw) -> FrequencyCurve:
    """Windows [V_mpp - dV, V_mpp + dV]; a window reaching the open-circuit voltage is
    infeasible (nan)."""
    v0 = mpp(array, lux).voltage
    voc = array.open_circuit_voltage(lux)
    dv = np.asarray(half_widths, dtype=float)
    f = np.full(dv.shape, np.nan)
    fc = np.full(dv.shape, np.nan)
    for k, h in enumerate(dv):
        if v0 + h < voc and v0 - h > 0:
            w = solar_window(array, lux, v0 - h, v0 + h, **kw)
            f[k], fc[k] = w.frequency, w.frequency_continuous
    return FrequencyCurve(lux, v0, dv, f, fc)


@dataclass(frozen=True)
class MaxFrequencyCurve:
    """Maximum over dV of the solar-only frequency vs light intensity (Fig 5.7)."""

    lux: np.ndarray
    best_half_width: np.ndarray
    max_frequency: np.ndarray


def max_frequency_vs_lux(array: SolarArray, lux_values, half_widths, **kw) -> MaxFrequencyCurve:
    lux = np.asarray(lux_values, dtype=float)
    best = [frequency_vs_half_width(array, x, half_widths, **kw).best() for x in lux]
    return MaxFrequencyCurve(lux, np.array([b[0] for b in best]), np.array([b[1] for b in best]))

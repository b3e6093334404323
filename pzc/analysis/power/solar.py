"""Single-diode solar-cell array model, its maximum power point and a fit to quoted MPPs
(thesis 5.1, Fig 5.3; 5.3: 32 cells in series, 17 mm x 17 mm, 200 lux -> 18.88 V at
0.804 uA, 400 lux -> 19.64 V at 1.75 uA).

The array of ``cells`` identical cells in series obeys the single-diode equation::

    I = Iph - I0 (exp((V + I Rs) / (Ns n Vt)) - 1) - (V + I Rs) / Rsh,
    Iph = k_lux * lux**g,   Vt = k_B T / q

with the photocurrent proportional to the light intensity (``g = lux_exponent = 1``,
the default) unless a fit frees ``g``;
with the series resistance ``Rs`` and shunt resistance ``Rsh`` of the whole array
(``Rs = 0`` and ``Rsh = inf`` by default). With ``Rs = 0`` the equation is explicit in
V; otherwise it is solved for I by Brent's method (the residual is monotone in I).

The Virtual Test Bed model of the thesis is not available; this stated model replaces it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import brentq, least_squares, minimize_scalar

K_B = 1.380649e-23     # J/K
Q_E = 1.602176634e-19  # C


@dataclass(frozen=True)
class SolarArray:
    """Parameters of the whole series array (SI units; ``k_lux`` in A/lux)."""

    k_lux: float                 # photocurrent per lux, A/lux
    i0: float                    # diode saturation current, A
    n: float                     # ideality factor
    cells: int = 32              # cells in series (thesis 5.3)
    temperature: float = 298.15  # K
    rs: float = 0.0              # series resistance of the array, Ohm
    rsh: float = math.inf        # shunt resistance of the array, Ohm
    lux_exponent: float = 1.0    # g in Iph = k_lux lux**g (1: proportional)

    @property
    def thermal_voltage(self) -> float:
        return K_B * self.temperature / Q_E

    @property
    def diode_voltage_scale(self) -> float:
        """Ns n Vt: the exponent scale of the array's diode."""
        return self.cells * self.n * self.thermal_voltage

    def photocurrent(self, lux: float) -> float:
        return self.k_lux * lux ** self.lux_exponent

    def current(self, v: float, lux: float) -> float:
        """Terminal current at voltage ``v`` (negative beyond the open-circuit voltage)."""
        iph = self.photocurrent(lux)
        if self.rs == 0.0:
            return self._residual_free(v, iph)
        f = lambda i: iph - self._diode(v + i * self.rs) - i  # noqa: E731
        lo, hi = -1.0, iph + 1e-12
        while f(lo) < 0:
            lo *= 2
        return brentq(f, lo, hi, xtol=1e-18, rtol=1e-14)

    def _diode(self, vd: float) -> float:
        shunt = vd / self.rsh if math.isfinite(self.rsh) else 0.0
        return self.i0 * math.expm1(vd / self.diode_voltage_scale) + shunt

    def _residual_free(self, v: float, iph: float) -> float:
        return iph - self._diode(v)

    def power(self, v: float, lux: float) -> float:
        return v * self.current(v, lux)

    def open_circuit_voltage(self, lux: float) -> float:
        iph = self.photocurrent(lux)
        if iph <= 0:
            return 0.0
        hi = self.diode_voltage_scale * math.log1p(iph / self.i0) * 1.01 + 1e-9
        return brentq(lambda v: self.current(v, lux), 0.0, hi, xtol=1e-12)


@dataclass(frozen=True)
class OperatingPoint:
    lux: float
    voltage: float
    current: float

    @property
    def power(self) -> float:
        return self.voltage * self.current


@dataclass(frozen=True)
class Curves:
    """I-V and P-V curves of the array at one light level (thesis Fig 5.3)."""

    lux: float
    voltage: np.ndarray
    current: np.ndarray
    power: np.ndarray
    mpp: OperatingPoint


def mpp(array: SolarArray, lux: float) -> OperatingPoint:
    """Maximum power point: maximise V I(V) on [0, Voc] (bounded scalar optimisation)."""
    voc = array.open_circuit_voltage(lux)
    res = minimize_scalar(lambda v: -array.power(v, lux), bounds=(0.0, voc),
                          method="bounded", options={"xatol": 1e-9 * max(voc, 1.0)})
    v = float(res.x)
    return OperatingPoint(lux, v, array.current(v, lux))


def curves(array: SolarArray, lux: float, points: int = 200) -> Curves:
    v = np.linspace(0.0, array.open_circuit_voltage(lux), points)
    i = np.array([array.current(x, lux) for x in v])
    return Curves(lux, v, i, v * i, mpp(array, lux))


# --- fit to quoted maximum power points --------------------------------------------

@dataclass(frozen=True)
class MppFit:
    """Result of :func:`fit_to_mpps`: the fitted array, the free parameter names, and
    the relative errors of the model's MPP voltage and current at each quoted point."""

    array: SolarArray
    fitted: tuple[str, ...]
    fixed: tuple[str, ...]
    quoted: tuple[OperatingPoint, ...]
    model: tuple[OperatingPoint, ...]

    @property
    def relative_errors(self) -> tuple[tuple[float, float], ...]:
        return tuple(((m.voltage - q.voltage) / q.voltage, (m.current - q.current) / q.current)
                     for q, m in zip(self.quoted, self.model))

    @property
    def max_relative_error(self) -> float:
        return max(abs(e) for pair in self.relative_errors for e in pair)


THESIS_MPPS = (OperatingPoint(200.0, 18.88, 0.804e-6), OperatingPoint(400.0, 19.64, 1.75e-6))

_FIT_ORDER = ("k_lux", "i0", "n", "rsh", "lux_exponent")


def fit_to_mpps(quoted=THESIS_MPPS, free: tuple[str, ...] = ("k_lux", "i0", "n", "rsh"),
                base: SolarArray | None = None) -> MppFit:
    """Least-squares fit of the free parameters to quoted MPPs (voltage and current).

    The default frees k_lux, I0, n and the shunt Rsh and keeps the photocurrent
    proportional to lux: four unknowns for the four quoted numbers, solved to round-off.
    With the ideal diode (Rsh = inf) and a proportional photocurrent the two MPPs cannot
    both be met (best least squares: about 4 % in current), because their currents grow
    by 2.18x for 2x the light. Freeing ``lux_exponent`` instead of ``rsh`` gives the
    ideal-diode solution, n = 1.244 (the independent check's 1.25).

    Residuals are the relative errors of the model MPP voltage and current, so two quoted
    points give four residuals. Free parameters are taken from ("k_lux", "i0", "n",
    "rsh"); everything else (cells, temperature, rs, the non-free ones) is fixed at
    ``base``. The starting point comes from the closed-form MPP conditions of the ideal
    diode (Rs = 0, Rsh = inf) through the first two quoted points.
    """
    unknown = set(free) - set(_FIT_ORDER)
    if unknown:
        raise ValueError(f"cannot fit {sorted(unknown)}; choose from {_FIT_ORDER}")
    start = _ideal_start(quoted, base or SolarArray(1e-9, 1e-12, 1.0), free)
    free = tuple(p for p in _FIT_ORDER if p in free)
    x0 = np.array([_to_x(p, getattr(start, p)) for p in free])

    def build(x):
        return replace(start, **{p: _from_x(p, xi) for p, xi in zip(free, x)})

    def residuals(x):
        arr = build(x)
        out = []
        for q in quoted:
            m = mpp(arr, q.lux)
            out += [(m.voltage - q.voltage) / q.voltage, (m.current - q.current) / q.current]
        return out

    sol = least_squares(residuals, x0, method="lm" if len(x0) <= 2 * len(quoted) else "trf",
                        xtol=1e-14, ftol=1e-14, gtol=1e-14)
    arr = build(sol.x)
    fixed = tuple(p for p in _FIT_ORDER + ("rs", "cells", "temperature")
                  if p not in free)
    return MppFit(arr, free, fixed, tuple(quoted), tuple(mpp(arr, q.lux) for q in quoted))


def _ideal_start(quoted, base: SolarArray, free) -> SolarArray:
    """Closed form for Rs = 0, Rsh = inf: at the MPP, I0 e^{V/a} = I a / V (dP/dV = 0), so
    e^{(V2-V1)/a} = (I2 V1)/(I1 V2) fixes a = Ns n Vt; then I0, and Iph = I (1 + a/V)."""
    q1, q2 = quoted[0], quoted[1]
    ratio = (q2.current * q1.voltage) / (q1.current * q2.voltage)
    a = (q2.voltage - q1.voltage) / math.log(ratio)
    n = a / (base.cells * base.thermal_voltage)
    i0 = q1.current * a / q1.voltage * math.exp(-q1.voltage / a)
    iph = [q.current * (1 + a / q.voltage) for q in (q1, q2)]
    g = base.lux_exponent
    if "lux_exponent" in free:
        g = math.log(iph[1] / iph[0]) / math.log(q2.lux / q1.lux)
    k = float(np.mean([i / q.lux ** g for i, q in zip(iph, (q1, q2))]))
    rsh = base.rsh
    if "rsh" in free and not math.isfinite(rsh):
        rsh = 1e3 * q1.voltage / q1.current      # start far above the diode's impedance
    return replace(base, k_lux=k, i0=i0, n=n, rsh=rsh, lux_exponent=g)


def _to_x(name: str, value: float) -> float:
    """Log scale for the positive parameters spanning decades."""
    return math.log(value) if name in ("k_lux", "i0", "rsh") else value


def _from_x(name: str, x: float) -> float:
    return math.exp(x) if name in ("k_lux", "i0", "rsh") else float(x)

"""Thesis section 4.4: the micro-robotic leg joint, in two readings of its parameters.

The printed data: discrete A, B (Ts = 0.1 ms), N = 25, x_d = (0.1 rad, 0 rad/s),
C = [1 0], measurement noise std 0.01 rad, disturbance std sqrt(10) V, initial-state
standard deviations "10^-1 and 10". The first state is weighted in the final error
(``W = diag(5.3141e4, 1)``: 5.3141e4 e_theta^2 + e_omega^2, in (rad/s)^2).

``reading="check"`` is the reading under which the thesis's reported numbers
(405.4 / 349.5 / 1400) are reproduced to within 0.5 %: the initial angle's standard
deviation is 0.01 rad. ``reading="printed"`` takes 0.1 rad literally; the best single
measurement time then moves from 16 to 17. Both are kept so that the difference stays
visible (docs/sensing.md has the table).
"""
from __future__ import annotations

import numpy as np

from .model import StochasticPlant

A_LEG = np.array([[0.984, 9.795e-5], [-270.343, 0.955]])
B_LEG = np.array([1.273e-4, 2.527])
ANGLE_WEIGHT = 5.3141e4
INITIAL_STD = {"check": (0.01, 10.0), "printed": (0.1, 10.0)}


def section_4_4(reading: str = "check", disturbance_var: float = 10.0,
                N: int = 25) -> StochasticPlant:
    """The 4.4.2 plant (partial measurement, C = [1 0]) in the chosen reading.

    ``disturbance_var`` is the variance of the input disturbance in V^2: 10 for
    4.4.2.1-2, 50 for the "higher disturbance level" of 4.4.2.3 (the thesis's "Q=50").
    """
    if reading not in INITIAL_STD:
        raise ValueError(f"reading must be one of {sorted(INITIAL_STD)}, got {reading!r}")
    s_theta, s_omega = INITIAL_STD[reading]
    return StochasticPlant(
        A=A_LEG, B=B_LEG, C=[[1.0, 0.0]],
        Q=[[disturbance_var]], R=[[0.01 ** 2]],
        P0=np.diag([s_theta ** 2, s_omega ** 2]),
        N=N, x_d=[0.1, 0.0], W=np.diag([ANGLE_WEIGHT, 1.0]), u_on=20.0,
        name=f"section 4.4 ({reading}, Q={disturbance_var:g} V^2)")

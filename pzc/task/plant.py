"""The sampled plant of an actuator and its final lines: the parts of a
:class:`pzc.task.switched.Load` (``discretize.py`` builds the plant; the task itself is a
:class:`pzc.task.switched.SwitchedTask`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from pzc.diagnostics import NO_SPAN, Span


@dataclass(frozen=True)
class DiscretePlant:
    """x(k+1) = A x(k) + B u(k) with u in volts; named signals s = S x.

    For physical actuators and discrete matrices S is the identity (the signals are the
    states). For transfer functions the state is chosen so that S is the identity when
    the numerator is a constant; with zeros S picks y and its well-defined derivatives.
    ``Ac``/``Bc`` keep the continuous model (None for discrete-only actuators) so the
    independent check can integrate the ODE instead of reusing A and B.
    """

    A: np.ndarray  # (n, n)
    B: np.ndarray  # (n,)
    Ts: float  # s
    S: np.ndarray  # (m, n)
    signal_names: tuple[str, ...]
    signal_units: tuple[str, ...]
    Ac: Optional[np.ndarray] = None
    Bc: Optional[np.ndarray] = None
    note: str = ""  # how it was obtained, e.g. "ZOH of eq 2.1 at 0.1 ms"

    @property
    def order(self) -> int:
        return int(self.A.shape[0])

    def signal_index(self, name: str) -> int:
        return self.signal_names.index(name)


@dataclass(frozen=True)
class FinalRow:
    """lo <= S[signal] x(N) <= hi, from a ``final`` line of the task.

    ``tolerance`` is ``math.inf`` for a target-only line (``final theta 0.3 rad`` under
    ``minimize error``): lo/hi are then -inf/+inf and the line is no constraint.
    ``weight`` is the SI weight w of the term w (s - target)² of ``minimize error``
    (thesis eq 2.9 with weights, eq 4.17); None for the other objectives.
    """

    signal: int
    target: float
    tolerance: float
    span: Span = NO_SPAN
    weight: Optional[float] = None

    @property
    def is_box(self) -> bool:
        """A hard constraint (finite tolerance), not a target only."""
        return bool(np.isfinite(self.tolerance))

    @property
    def lo(self) -> float:
        return self.target - self.tolerance

    @property
    def hi(self) -> float:
        return self.target + self.tolerance

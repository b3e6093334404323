"""The signal names a task may constrain in ``start`` and ``final``.

* physical actuator (eq 2.1): ``theta`` [rad] and ``omega`` [rad/s];
* discrete actuator: the declared ``states``;
* transfer function num/den (eqs 2.15, 2.16) of order n = deg(den) and relative degree
  r = deg(den) - deg(num) >= 1: the output y and its first r-1 derivatives, the ones
  that do not depend on the input's impulses. Names: ``y, ydot`` when n == 2, otherwise
  ``y, d1y, d2y, ...``.
"""
from __future__ import annotations

from pzc.semantic import model
from pzc.semantic.units import with_time_power


def transfer_signal_names(order: int, relative_degree: int) -> tuple[str, ...]:
    """Names of y and its well-defined derivatives for a transfer function."""
    if order == 2:
        names = ("y", "ydot")
    else:
        names = ("y",) + tuple(f"d{k}y" for k in range(1, max(order, 1)))
    return names[: max(1, min(relative_degree, order))]


def _degree(coeffs) -> int:
    return len(coeffs) - 1


def signal_infos(actuator: model.Actuator) -> tuple[model.SignalInfo, ...]:
    """The signals of an actuator with their SI unit texts."""
    if isinstance(actuator, model.PhysicalActuator):
        return (model.SignalInfo("theta", "rad"), model.SignalInfo("omega", "rad/s"))
    if isinstance(actuator, model.DiscreteActuator):
        return tuple(actuator.states)
    if isinstance(actuator, model.TransferActuator):
        order = _degree(actuator.den)
        rel = order - _degree(actuator.num)
        names = transfer_signal_names(order, rel)
        return tuple(model.SignalInfo(n, with_time_power(actuator.output_unit, k))
                     for k, n in enumerate(names))
    raise TypeError(f"not an actuator: {actuator!r}")

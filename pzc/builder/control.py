"""python-control interop: an actuator from a ``control.StateSpace`` or
``control.TransferFunction``, and a compiled task's discretised plant back as a
``control.StateSpace`` (docs/python.md, "python-control").

``control`` is an optional extra (``pip install 'pzc[control]'``), imported only here,
inside the functions that use it.

A continuous system becomes a ``transfer`` actuator (its transfer function, thesis eqs
2.15-2.16; pzc chooses the state realisation and discretises it by zero-order hold at the
task's sample time, eq 2.3). A discrete system becomes a discrete actuator (``A``, ``B``,
``sample`` = its ``dt``, named ``states``): its states are its signals (a state space's
outputs C, D are not used; a discrete transfer function is realised by ``control.ss``), and a task at
another sample time resamples it through its continuous equivalent exactly as for a
discrete actuator written in a ``.pzs`` file (E-resampling when there is none).
"""
from __future__ import annotations

import numpy as np

from pzc.codes import Code
from pzc.diagnostics import API_CALL, Diagnostic, PzcError, type_name, wrong_argument

INSTALL_HINT = "install python-control: pip install 'pzc[control]' (or pip install control)"


def import_control():
    """The ``control`` package, or a PzcError saying how to install it."""
    try:
        import control
    except ImportError:
        raise PzcError(Diagnostic(Code.API_ARGUMENT, "python-control is not installed", API_CALL,
                                  expected="the optional dependency 'control'", help=INSTALL_HINT)) from None
    return control


def actuator_fields(system, output: str = "rad", states=None) -> dict:
    """The actuator fields (as the builder takes them) of a SISO control system whose
    input is the actuator voltage. ``output``: the unit of a continuous system's output;
    ``states``: names and units of a discrete system's states (dict or ``"x rad"`` list)."""
    control = import_control()
    if not isinstance(system, (control.StateSpace, control.TransferFunction)):
        raise wrong_argument(f"pzc.Actuator.from_control(system): expected a control.StateSpace or "
                             f"control.TransferFunction, got {type_name(system)}", repr(system)[:80],
                             "a SISO python-control system")
    # a discrete state space's signals are its states, so its outputs (C, D) do not matter
    state_signals = isinstance(system, control.StateSpace) and system.isdtime(strict=True)
    if system.ninputs != 1 or (system.noutputs != 1 and not state_signals):
        raise wrong_argument(f"pzc.Actuator.from_control: the system has {system.ninputs} inputs and "
                             f"{system.noutputs} outputs", repr(system)[:80],
                             "one input (the actuator voltage) and one output",
                             "select one channel, e.g. sys[0, 0]")
    if system.isdtime(strict=True):
        return _discrete_fields(control, system, states)
    if system.dt is None:
        raise wrong_argument("pzc.Actuator.from_control: the system's time base is unspecified (dt=None)",
                             repr(system)[:80], "a continuous (dt=0) or discrete (dt>0) system")
    num, den = (np.atleast_1d(np.squeeze(p)) for p in control.tfdata(control.tf(system)))
    return {"transfer": f"({_polynomial(num)}) / ({_polynomial(den)})", "output": output}


def _polynomial(coefficients) -> str:
    """Coefficients (highest power first) as an expression in s: ``2*s^2 + 3*s + 4``."""
    from pzc.builder.render import text

    c = np.trim_zeros(np.asarray(coefficients, dtype=float), "f")
    n = len(c) - 1
    terms = [f"{text(float(a))}*s^{n - i}" if n - i > 1 else f"{text(float(a))}*s" if n - i == 1
             else text(float(a)) for i, a in enumerate(c) if a != 0]
    return " + ".join(terms).replace("+ -", "- ") or "0"


def _discrete_fields(control, system, states) -> dict:
    ss = control.ss(system)
    A, B = np.asarray(ss.A, float), np.asarray(ss.B, float)[:, 0]
    if states is None:
        raise wrong_argument("pzc.Actuator.from_control: a discrete system needs states=, the names "
                             "and units of its states (they are the actuator's signals)",
                             repr(system)[:80], f"states= with {A.shape[0]} names and units, "
                             "e.g. {'theta': 'rad', 'omega': 'rad/s'}")
    return {"A": A, "B": B, "sample": f"{float(system.dt)!r} s", "states": states}


def to_control(compiled, actuator: str | None = None):
    """The discretised plant of ``compiled`` (pzc.build's Compiled) as a discrete
    ``control.StateSpace``: x(k+1) = A x(k) + B u(k), outputs the actuator's named
    signals (y = S x), dt the task's sample time. ``actuator`` picks one of several."""
    control = import_control()
    loads = getattr(getattr(compiled, "switched", None), "loads", None)
    if loads is None:
        raise wrong_argument(f"pzc.to_control(compiled): expected the Compiled of pzc.build, got "
                             f"{type_name(compiled)}", repr(compiled)[:80], "pzc.build(spec, task)")
    names = [load.name for load in loads if not load.scenario]
    if actuator is None and len(names) > 1:
        raise wrong_argument(f"pzc.to_control: the task drives {len(names)} actuators", ", ".join(names),
                             "actuator= one of " + ", ".join(names))
    wanted = names[0] if actuator is None else actuator
    load = next((x for x in loads if not x.scenario and x.name == wanted), None)
    if load is None:
        raise wrong_argument(f"pzc.to_control: no actuator {actuator!r} in the task", str(actuator),
                             "one of " + ", ".join(names))
    p = load.plant
    S = np.asarray(p.S, float)
    return control.ss(np.asarray(p.A, float), np.asarray(p.B, float).reshape(-1, 1), S,
                      np.zeros((S.shape[0], 1)), p.Ts, inputs=["u"], outputs=list(p.signal_names),
                      name=load.name)

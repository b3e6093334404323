"""The same conformance through the language and ``pzc.compile``: a small on-off spec and
a small Case-2 recovery spec, each objective on every registered back end (certificate
and reference solves off, so each back end answers for itself), against brute force of
the compiled task; and, with the certificate on, the Case-2 answer proved twice."""
from __future__ import annotations

import pytest

import brute
import mode_tasks
from conformance_policy import BACKENDS, EXACT, OPTIONS, REPORTED, check_status, check_value
from conformance_tasks import LevelKind, ModeKind
from pzc.ir import Status

ACTUATOR = """
actuator leg {
    inertia 1.4e-12 kg*m^2  damping 2.7e-10 N*m*s/rad  stiffness 4.4e-6 N*m/rad
    gain 2.8e-8 N*m/V  capacitance 1 nF
}
"""
ONOFF = ACTUATOR + """
circuit onoff {
    supply 20 V
    level off 0 V
    level on  20 V
    off -> on   charge
    on  -> off  drain
}
task short {
    actuator leg  circuit onoff  sample 0.1 ms  steps 8
    final theta THETA rad +- 0.002 rad
    final omega OMEGA rad/s +- 20 rad/s
    OBJECTIVE
}
"""
RECOVERY = ACTUATOR + """
circuit recovery {
    supply 20 V  inductance 200 nH  resistance 2 Ohm
    node u  node us 1 nF
    mode w1 charge  { u = supply, us = 0 V }
    mode w2 drain   { u = 0 V, us = 0 V }
    mode w3 recover { exchange u us }
    mode w5 hold    { }
    mode w7 drain   { u = 0 V }
    initial w2
}
task short {
    actuator leg  circuit recovery  sample 0.1 ms  steps 5
    final theta THETA rad +- 0.002 rad
    final omega OMEGA rad/s +- 20 rad/s
    OBJECTIVE
}
"""
#: (spec, objective line, a legal sequence the final box is centred on, task kind)
SPECS = {
    "onoff-energy": (ONOFF, "minimize energy", (1, 1, 0, 0, 0, 1, 0, 0), LevelKind),
    "onoff-switches": (ONOFF, "minimize switches", (1, 1, 0, 0, 0, 1, 0, 0), LevelKind),
    "recovery-energy": (RECOVERY, "minimize energy", (0, 2, 3, 2, 3), ModeKind),
    "recovery-final": (RECOVERY, "maximize final us", (0, 2, 3, 2, 3), ModeKind),
}


def final_signals(task, seq):
    if hasattr(task, "loads"):
        c = task.run(seq)
        return task.free_responses()[0] + task.input_maps()[0] @ c[:, 0]
    return brute.simulate(task, seq)


def spec_text(name: str) -> str:
    """The spec with its final box centred on where the fixed legal sequence ends."""
    import pzc

    text, objective, seq, _ = SPECS[name]
    probe = pzc.build(pzc.loads(text.replace("THETA", "0").replace("OMEGA", "0")
                                .replace("OBJECTIVE", objective))).switched
    s = final_signals(probe, seq)
    return (text.replace("THETA", f"{s[0]:.6f}").replace("OMEGA", f"{s[1]:.6f}")
            .replace("OBJECTIVE", objective))


@pytest.fixture(scope="module")
def specs():
    import pzc

    out = {}
    for name, (_, _, _, kind) in SPECS.items():
        spec = pzc.loads(spec_text(name))
        task = pzc.build(spec).switched
        best = (mode_tasks.brute_force(task) if kind is ModeKind else brute.brute_force(task))[0]
        assert best is not None
        out[name] = (spec, task, kind, best)
    return out


@pytest.mark.parametrize("name", sorted(SPECS))
@pytest.mark.parametrize("backend", BACKENDS)
def test_spec_task(specs, backend, name):
    import pzc

    spec, task, kind, best = specs[name]
    result = pzc.compile(spec, backend=backend, solve_options=OPTIONS)
    assert result.backend == backend
    check_status(backend, Status(result.status), feasible=True)
    if result.status not in ("optimal", "feasible"):
        return
    assert result.checked, f"{backend}: pzc's own check failed"
    names = task.mode_names
    seq = [names.index(n) for n in result.sequence]
    kind.check_answer(task, seq)
    unit = kind.unit(task)
    value = kind.value(task, seq)
    assert REPORTED.close(result.objective, value, unit), (result.objective, value)
    check_value(backend, Status(result.status), value, best, unit, kind.maximize(task))
    if result.status == "optimal":
        assert EXACT.close(result.objective, best, unit)


def test_certificate_names_both_provers_when_the_milp_also_proves():
    """With the certificate on (the default), a Case-2 MILP answer is proved twice."""
    import numpy as np

    import pzc

    result = pzc.compile(pzc.loads(spec_text("recovery-energy")), backend="highs")
    assert result.status == "optimal"
    assert result.certificate["proved_by"] == "highs and enumerate (exact DP)"
    assert result.certificate["exact"]["objective"] == pytest.approx(result.objective, rel=1e-9)
    assert np.isclose(result.certificate["milp"]["objective"], result.objective, rtol=1e-6)

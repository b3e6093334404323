"""The independent check integrates stiff actuators implicitly (found by fuzzing: a damping
of 1e6 in a transfer function puts a pole at -2e10 1/s, and the explicit DOP853 run never
finished). The integrated final state must still equal the ZOH recursion's."""
import numpy as np
import pytest

import pzc.pipeline as api
from pzc.analysis.simulate import STIFF_STEPS, integrate, recursion

STIFF = """
actuator joint {
    transfer    1 / (5.0039e-5*s^2 + 1e6*s + 164.6091)
    output      rad
    capacitance 1 nF
}
circuit onoff {
    supply 20 V
    level off 0 V
    level on  20 V
    off -> on  charge
    on  -> off drain
}
task t {
    actuator joint
    circuit  onoff
    sample   0.1 ms
    steps    20
    final    y 0 rad +- 1 rad
    minimize energy
}
"""


def test_a_stiff_actuator_is_checked_and_agrees_with_the_recursion():
    compiled = api.build(api.loads(STIFF), "t")
    plant = compiled.discrete.plant
    assert np.max(np.abs(np.linalg.eigvals(plant.Ac))) * plant.Ts > STIFF_STEPS  # really stiff
    u = np.array([20.0] * 5 + [0.0] * 10 + [20.0] * 5)
    x0 = np.zeros(plant.Ac.shape[0])
    by_ode = integrate(plant, x0, u)
    by_zoh = recursion(plant, x0, u)[-1]
    assert by_ode == pytest.approx(by_zoh, rel=1e-6, abs=1e-15)
    result = api.compile(api.loads(STIFF), task="t")
    assert result.status == "optimal" and result.checked

"""Random small charge-recovery (Case-2) tasks: every back end against brute force.

``tests/mode_tasks.brute_force`` walks every mode sequence with the task's own maps and
shares nothing with the lowering or the DP; here each MILP back end (HiGHS direct,
Pyomo, cvxpy) and the exact DP must find the same optimum, and their sequences must
re-run into the final boxes. The spec-level test does the same through the language
and ``pzc.compile`` (certificate switched off, so each back end answers for itself).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mode_tasks import brute_force, random_mode_task
from pzc.backends import SolveOptions, get_backend
from pzc.compiler.mode_lower import decode_modes, lower_modes
from pzc.compiler.passes.scaling import unscale_x
from pzc.ir import Status

MILP_BACKENDS = ["highs", "pyomo", "cvxpy"]


def linear_instance(seed: int):
    """random_mode_task, with eq 3.12 energy replaced by the linear convention."""
    task = random_mode_task(seed, steps=4)
    if task.objective == "energy":
        task = replace(task, energy_convention="drawn")
    return task


def value_of(task, modes) -> float:
    if task.objective == "final":
        return float(task.run(modes)[-1, task.objective_node])
    return float(task.sequence_cost(modes)["energy_J"])


def assert_inside(task, modes) -> None:
    assert task.legal(modes)
    if task.charge_limit is not None:
        assert task.sequence_cost(modes)["charges"] <= task.charge_limit
    c = task.run(modes)
    for load, phi, free in zip(task.loads, task.input_maps(), task.free_responses()):
        s = free + phi @ c[:, load.node]
        for r in load.final:
            assert r.lo - 1e-6 * r.tolerance <= s[r.signal] <= r.hi + 1e-6 * r.tolerance


@pytest.mark.parametrize("seed", [0, 1, 2, 4, 5, 7])
def test_every_backend_matches_brute_force_on_mode_tasks(seed):
    task = linear_instance(seed)
    best, _ = brute_force(task)
    lowered = lower_modes(task)
    for backend in MILP_BACKENDS + ["enumerate"]:
        sol = get_backend(backend).solve(lowered.ir, task, SolveOptions())
        if best is None:
            assert sol.status == Status.INFEASIBLE, backend
            continue
        assert sol.status == Status.OPTIMAL, backend
        modes = sol.levels if sol.levels is not None else decode_modes(
            lowered, unscale_x(lowered.ir.scaling, sol.x))
        assert_inside(task, modes)
        scale = task.supply if task.objective == "final" else 1e-9
        assert value_of(task, modes) == pytest.approx(best, abs=1e-6 * scale), backend


SPEC = """
actuator leg {
    inertia 1.4e-12 kg*m^2  damping 2.7e-10 N*m*s/rad  stiffness 4.4e-6 N*m/rad
    gain 2.8e-8 N*m/V  capacitance 1 nF
}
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
    actuator leg  circuit recovery  sample 0.1 ms  steps 6
    final theta THETA rad +- 0.002 rad
    final omega OMEGA rad/s +- 20 rad/s
    OBJECTIVE
}
"""


def spec_text(objective: str, seq=(0, 2, 3, 3, 2, 3)) -> str:
    """A box centred on where a fixed legal sequence ends, so the task is feasible."""
    import pzc

    probe = pzc.build(pzc.loads(SPEC.replace("THETA", "0").replace("OMEGA", "0")
                                .replace("OBJECTIVE", "minimize energy")))
    task = probe.discrete
    c = task.run(seq)
    s = task.free_responses()[0] + task.input_maps()[0] @ c[:, 0]
    return (SPEC.replace("THETA", f"{s[0]:.6f}").replace("OMEGA", f"{s[1]:.6f}")
            .replace("OBJECTIVE", objective))


@pytest.mark.parametrize("objective", ["minimize energy", "maximize final us"])
def test_spec_tasks_agree_across_backends(objective):
    import pzc

    spec = pzc.loads(spec_text(objective))
    compiled = pzc.build(spec)
    best, _ = brute_force(compiled.discrete)
    assert best is not None
    for backend in MILP_BACKENDS + ["enumerate"]:
        result = pzc.compile(spec, backend=backend, solve_options=SolveOptions(certify=False))
        assert result.status == "optimal" and result.checked, backend
        assert result.objective == pytest.approx(best, rel=1e-6, abs=1e-12), backend
        assert result.backend == backend and result.certificate["proved_by"]


def test_certificate_names_both_provers_when_the_milp_also_proves():
    import pzc

    result = pzc.compile(pzc.loads(spec_text("minimize energy")), backend="highs")
    assert result.status == "optimal"
    assert result.certificate["proved_by"] == "highs and enumerate (exact DP)"
    assert result.certificate["exact"]["objective"] == pytest.approx(result.objective, rel=1e-9)
    assert np.isclose(result.certificate["milp"]["objective"], result.objective, rtol=1e-6)

"""pzc.pipeline: one Compiled over SwitchedTask for both kinds of circuit, back ends routed
by their declared capabilities (never by name), the certificate policy of pzc.certify."""
from __future__ import annotations

import numpy as np
import pytest

import pzc
import pzc.pipeline as pipeline
from conftest import EXAMPLES
from pzc import certify
from pzc.ir import Solution, Status
from pzc.solvers import SolveOptions, get_backend
from pzc.task.from_levels import is_level_task
from pzc.task.switched import SwitchedTask

# a mode circuit whose two modes are constant (A_m = 0): finite-state, yet not a level task
CONSTANT_MODES = """
actuator leg { inertia 1.4e-12 kg*m^2  damping 2.7e-10 N*m*s/rad  stiffness 4.4e-6 N*m/rad
               gain 2.8e-8 N*m/V  capacitance 1 nF }
circuit onoff { supply 20 V  node u
                mode w1 charge { u = supply }  mode w2 drain { u = 0 V }  initial w2 }
task t { actuator leg circuit onoff sample 0.1 ms horizon 2 ms
         final theta 0.14 rad +- 0.01 rad minimize energy }
"""


def test_both_kinds_compile_to_a_switched_task():
    level = pipeline.build(pipeline.load(EXAMPLES / "table21.pzs"))
    circuit = pipeline.build(pipeline.load(EXAMPLES / "recovery_dynamic.pzs"), "dynamic")
    assert isinstance(level.switched, SwitchedTask) and isinstance(circuit.switched, SwitchedTask)
    assert is_level_task(level.switched) and level.switched.is_finite_state
    assert not is_level_task(circuit.switched) and not circuit.switched.is_finite_state
    assert certify.wanted(circuit.switched) and not certify.wanted(level.switched)


def test_a_finite_state_mode_circuit_keeps_the_circuit_path_and_its_certificate():
    compiled = pipeline.build(pipeline.loads(CONSTANT_MODES, "constant.pzs"))
    assert compiled.switched.is_finite_state and not is_level_task(compiled.switched)
    result = pipeline.finish(compiled, "highs", *pipeline.solve(compiled, "highs"))
    assert result.status == "optimal" and result.energy_J == pytest.approx(400e-9, rel=1e-12)
    assert result.certificate["proved_by"] == "highs and enumerate (exact DP)"
    assert result.circuit_nodes == ["u"] and "products" in result.formulation


class _Heuristic:
    """A back end under a name the pipeline has never heard of, declaring `heuristic`."""

    name = "made-up"
    capabilities = frozenset({"integer", "task", "heuristic"})

    def __init__(self, real):
        self.real = real

    def solve(self, ir, task, options):
        return self.real.solve(ir, task, options)


def test_a_back_end_is_routed_by_its_capabilities_not_its_name(monkeypatch):
    """A heuristic under any name answers for itself: the exact DP does not run as its
    certificate (it would be `proved_by` otherwise)."""
    def no_dp(*args, **kwargs):
        raise AssertionError("a heuristic's answer is never certified")

    monkeypatch.setattr(pipeline, "get_backend", lambda name: _Heuristic(get_backend("osqp")))
    monkeypatch.setattr(certify, "exact", no_dp)
    coarse = (EXAMPLES / "recovery_dynamic.pzs").read_text().replace(  # 10 steps, not 20
        "    circuit  recovery\n    sample   0.1 ms\n    horizon  2 ms\n    final    theta 0.14",
        "    circuit  recovery\n    sample   0.2 ms\n    horizon  2 ms\n    final    theta 0.14")
    assert "sample   0.2 ms" in coarse
    compiled = pipeline.build(pipeline.loads(coarse, "recovery_dynamic.pzs"), "least_energy")
    sol, modes = pipeline.solve(compiled, "made-up", SolveOptions(reference=False))
    cert = sol.info["certificate"]
    assert cert["proved_by"] is None
    assert cert["milp"]["reason"] == "--backend made-up (a heuristic answers for itself)"
    assert modes is not None and sol.status.has_solution


def test_finish_reports_the_check_as_data_for_both_kinds():
    """One build_result: the level task's input is its level voltages, the circuit's is
    the actuator node re-run from the mode maps; neither reports the other's fields."""
    level = pzc.compile(EXAMPLES / "table21.pzs", backend="enumerate")
    circuit = pzc.compile(EXAMPLES / "recovery_dynamic.pzs", "dynamic", backend="enumerate")
    assert level.circuit_nodes == [] and level.certificate is None and level.bounds is None
    assert set(level.formulation) == {"transitions", "dynamics", "scaled", "passes"}
    assert circuit.circuit_nodes == ["u", "us"] and circuit.certificate["proved_by"]
    assert set(circuit.formulation) == {"transitions", "products", "scaled", "passes"}
    assert np.array_equal(circuit.circuit_V[:, 0], circuit.input_V)
    assert circuit.objective == pytest.approx(16.2386, abs=1e-4)


def test_pipeline_compile_refuses_a_robust_task_that_pzc_compile_routes():
    spec = pipeline.load(EXAMPLES / "robust.pzs")
    with pytest.raises(ValueError, match="has a robust line: use pzc.compile"):
        pipeline.compile(spec, "sim")


def test_a_solution_without_a_sequence_reports_none():
    compiled = pipeline.build(pipeline.load(EXAMPLES / "table21.pzs"))
    result = pipeline.finish(compiled, "highs", Solution(Status.TIME_LIMIT, solver="highs"), None)
    assert result.status == "time-limit" and result.sequence == [] and result.objective is None

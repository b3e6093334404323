"""Every shipped example still gives the result its README line states, cross-checked
by a second back end (exact enumeration where the horizon allows)."""
from __future__ import annotations

from pathlib import Path

import pytest

import pzc

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
CU2 = 1e-9 * 20.0**2  # one charging of 1 nF to 20 V from a 20 V supply

# file, task, charges, switches, energy (J), {signal: final value}, second back end.
# Final values are pinned only where the optimum is unique: several pulse positions tie
# exactly in cost for the others, and the solver may return any of them.
CASES = [
    ("brief", "step", 1, 2, CU2 + 4 * 400 / 3e9 * 1e-4, {}, "enumerate"),
    ("table21", "loose", 1, 2, CU2 + 4 * 400 / 3e9 * 1e-4, {}, "enumerate"),
    ("table21", "strict", 2, 4, 2 * CU2 + 4 * 400 / 3e9 * 1e-4, {"theta": 0.290889}, "enumerate"),
    ("table21", "strict_switches", 2, 3, None, {}, "enumerate"),
    ("bimorph", "volts", 1, 2, CU2, {"y": 0.525350}, "enumerate"),
    ("bimorph", "normalised", 1, 2, 1e-9, {}, "enumerate"),
    ("bimorph", "normalised_058", 1, 2, 1e-9, {}, "enumerate"),
    ("mems_joint", "reach", 2, 4, None, {}, "cvxpy"),
]


@pytest.mark.parametrize("name,task,charges,switches,energy,finals,second", CASES,
                         ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_example_result(name, task, charges, switches, energy, finals, second):
    spec = pzc.load(EXAMPLES / f"{name}.pzs")
    result = pzc.compile(spec, task=task, backend="highs")
    assert result.status == "optimal" and result.checked
    assert (result.charges, result.switches) == (charges, switches)
    if energy is not None:
        assert result.energy_J == pytest.approx(energy, rel=1e-9)
    for signal, value in finals.items():
        assert result.final[signal] == pytest.approx(value, abs=2e-6)
    other = pzc.compile(spec, task=task, backend=second)
    assert other.status == "optimal" and other.checked
    assert other.objective == pytest.approx(result.objective, rel=1e-9)


def test_strict_box_needs_more_switchings_than_the_loose_one():
    """Figs 2.4/2.5: 2 switches for the loose box, 3 for the strict one."""
    spec = pzc.load(EXAMPLES / "table21.pzs")
    loose = pzc.compile(spec, task="loose")
    strict = pzc.compile(spec, task="strict_switches")
    assert loose.switches == 2 and strict.switches == 3

"""`gait` blocks (thesis 5.2-5.4, Fig 5.8): per-step chargings, required vs available
switching frequency, the source decision and the range on the battery."""
import pytest

import pzc.pipeline as api
from conftest import EXAMPLES
from pzc.analysis.power.gait import gait_report
from tests.test_language_errors import one, where

EXAMPLE = EXAMPLES / "tripod.pzs"


@pytest.fixture(scope="module")
def spec():
    return api.load(EXAMPLE)


def test_slow_tripod_runs_on_the_solar_array(spec):
    rep = gait_report(spec, spec.gaits["slow"])
    assert [t["chargings"] for t in rep["tasks"]] == [1, 2, 1] and rep["chargings_per_step"] == 4
    assert rep["actuator_energy_per_step_J"] == pytest.approx(1600.2e-9, rel=1e-4)
    assert rep["required_chargings_per_s"] == 8 and rep["source"] == "solar"
    assert rep["solar_chargings_per_s"] == pytest.approx(15.42, rel=1e-3)
    # 7.2 J x 20 % over 4 x 0.9585 uJ per step, 1 mm each
    assert rep["battery_steps"] == pytest.approx(3.756e5, rel=1e-3)
    assert rep["battery_range_m"] == pytest.approx(375.6, rel=1e-3)


def test_fast_tripod_needs_the_battery(spec):
    rep = gait_report(spec, spec.gaits["fast"])
    assert rep["required_chargings_per_s"] == 80 and rep["source"] == "battery"


def test_unknown_names_are_positioned():
    text = EXAMPLE.read_text().replace("    move   outer, middle, outer\n}\n\ngait fast",
                                       "    move   outer, midle, outer\n}\n\ngait fast", 1)
    d = one(text)
    assert d.code == "E-unknown-name" and d.text == "midle" and d.help == "did you mean 'middle'?"
    d = one(EXAMPLE.read_text().replace("power  robot\n    rate   2 Hz", "power  robt\n    rate   2 Hz", 1))
    assert d.code == "E-unknown-name" and d.help == "did you mean 'robot'?"


# `pzc gait tripod.pzs --name fast --json` (the battery): test_cli_smoke.py, a real process

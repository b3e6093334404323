"""`power` blocks (thesis chapter V) and `pzc power`: values, errors, the report."""
import json

import pytest

import pzc.pipeline as api
from conftest import EXAMPLES, run_cli
from pzc.analysis.power.from_spec import report
from pzc.semantic.analyser import analyse
from tests.test_language_errors import one, where

EXAMPLE = EXAMPLES / "power.pzs"
BLOCK = """power p {{
    storage 1 uF
    window  {window}
    {extra}
}}
"""


def src(window="18 V .. 19 V", extra=""):
    return BLOCK.format(window=window, extra=extra)


def test_values_in_si():
    p = analyse(src(extra="light 200 lux solar cells 32, ideality 1.2 battery capacity 50 uA*h, "
                          "mass 10 mg, density 200 W*h/kg converter 25 % gait step 1 mm"), "p.pzs").powers["p"]
    assert p.storage == pytest.approx(1e-6) and p.window == (18.0, 19.0)
    assert p.solar == {"cells": 32, "ideality": 1.2} and p.light == 200
    assert p.battery["capacity"] == pytest.approx(0.18) and p.battery["density"] == pytest.approx(720e3)
    assert p.converter == 0.25 and p.gait == {"step": pytest.approx(1e-3)}
    assert (p.loss, p.load) == (600e-9, 1e-9)  # the thesis's defaults


def test_window_must_run_upwards():
    d = one(src(window="19 V .. 18 V"))
    assert where(d) == ("E-power-window", 3, 13) and "upwards" in d.message


def test_unknown_setting_suggests():
    d = one(src(extra="solar idealty 1.2"))
    assert where(d) == ("E-unknown-name", 4, 11) and d.help == "did you mean 'ideality'?"


def test_cell_count_is_a_whole_number():
    d = one(src(extra="light 200 lux solar cells .5, area 289 mm^2"))
    assert where(d) == ("E-whole", 4, 31) and "whole number" in d.message and d.help == "e.g. `cells 1`"


def test_plain_numbers_stay_in_the_computed_range():
    # fuzzing: `cells 1e309` overflowed, `converter 1e-320 %` divided by zero in pzc power
    d = one(src(extra="light 200 lux solar cells 1e309, area 289 mm^2"))
    assert where(d) == ("E-number", 4, 31) and "outside the range" in d.message
    d = one(src(extra="battery voltage 3.8 V, resistance 1 kOhm converter 1e-320 %"))
    assert d.code == "E-number" and d.text == "1e-320" and "outside the range" in d.message


def test_units_are_checked():
    assert one(src(extra="battery voltage 3.8 A")).code == "E-dimension"
    assert one(src(extra="solar cells 32 V")).code == "E-dimension"
    assert one(src(extra="battery voltage 3.8")).code == "E-dimension"


def test_missing_window_and_bad_efficiency():
    d = one("power p { storage 1 uF }")
    assert d.code == "E-missing-field" and "window" in d.message
    d = one(src(extra="converter 120 %"))
    assert d.code == "E-percent" and d.text == "120"


def test_a_window_without_one_whole_charging_is_refused_at_its_cause():
    # 1 uF from 19 V shares down to 18.98 V; a 600 J loss (fuzzing found `loss 600 N*m/rad`,
    # which is joules) leaves nothing, so pzc power would have no per-charging figure
    d = one(src(extra="loss 600 J"))
    assert where(d) == ("E-power-window", 4, 10) and "no whole charging" in d.message and "600 J" in d.message
    # no loss, but charge sharing alone leaves the narrow window: point at the window
    d = one(src(window="18.99 V .. 19 V", extra="load 10 nF loss 0 J"))
    assert where(d) == ("E-power-window", 3, 13) and "charge sharing alone" in d.message


@pytest.fixture(scope="module")
def spec():
    return api.load(EXAMPLE)


def test_sharing_counts(spec):
    """1 uF, 19 -> 18 V into 1 nF: 54 ideal chargings, 19 whole (19.6) with 600 nJ lost
    per charging — the thesis's "about 20" (chapter I); no stated parameter gives its 17."""
    s = report(spec.powers["sharing"])["storage"]
    assert (s["ideal_chargings"], s["chargings"]) == (54, 19)
    assert s["chargings_continuous"] == pytest.approx(19.62, abs=0.01)


def test_thesis_system(spec):
    r = report(spec.powers["thesis"])
    sol, b = r["solar"], r["battery"]
    assert sol["mpp_V"] == pytest.approx(18.88, rel=1e-6) and sol["mpp_A"] == pytest.approx(0.804e-6, rel=1e-6)
    assert sol["recharge_s"] == pytest.approx(1.751, rel=1e-3)
    assert sol["frequency_per_s"] == pytest.approx(15.42, rel=1e-3)  # charge sharing + 600 nJ
    assert sol["frequency_if_loss_is_the_whole_cost_per_s"] == pytest.approx(25.12, rel=1e-3)  # thesis 24.78
    assert b["max_power_W"] == pytest.approx(3.61e-3, rel=1e-3) and not b["warnings"]
    assert b["life"]["steps"] == pytest.approx(5.008e5, rel=1e-3)


def test_implied_battery_power_is_flagged(spec):
    b = report(spec.powers["implied"])["battery"]
    assert b["recharge_s"] == pytest.approx(0.24e-3, rel=2e-3)
    assert b["warnings"] and "exceeds" in b["warnings"][0]


def test_cli(tmp_path):
    code, out, err = run_cli("power", EXAMPLE, "--json")
    assert code == 0, err
    assert json.loads(out)["power"] == "thesis"
    code, out, _ = run_cli("power", EXAMPLE, "--name", "implied")
    assert code == 1 and "warning: battery" in out


def test_plots(tmp_path):
    code, _, err = run_cli("power", EXAMPLE, "--plot", tmp_path)
    assert code == 0, err
    for name in ("fig5_3.png", "fig5_6.png", "fig5_7.png"):
        assert (tmp_path / name).stat().st_size > 5000


def test_area_scales_the_currents(spec):
    """Twice the thesis's 17 x 17 mm² at 200 lux: twice the MPP current at the same voltage."""
    from dataclasses import replace as dc_replace

    p = spec.powers["thesis"]
    big = dc_replace(p, solar={"cells": 32, "area": 2 * 289e-6})
    a, b = report(p)["solar"], report(big)["solar"]
    assert b["mpp_V"] == pytest.approx(a["mpp_V"], rel=1e-6) and b["mpp_A"] == pytest.approx(2 * a["mpp_A"], rel=1e-6)
    assert b["recharge_s"] < a["recharge_s"]


def test_mpp_vs_light_reproduces_the_quoted_points(spec):
    by = {m["lux"]: m for m in report(spec.powers["thesis"])["solar"]["mpp_vs_light"]}
    assert by[200.0]["V"] == pytest.approx(18.88, rel=1e-6) and by[400.0]["A"] == pytest.approx(1.75e-6, rel=1e-6)
    assert by[100.0]["W"] < by[200.0]["W"] < by[400.0]["W"] < by[800.0]["W"]

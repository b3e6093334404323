"""Thesis Table 3.3 (section 3.4): examples/table33.py and examples/table33.pzs.

CI runs the first tolerance pair (on-off and both inductances, 3 points, a few seconds)
and pins pzc's numbers from the full run; the whole 12-point study is marked slow.
"""
from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import pytest

import pzc

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "examples" / "table33.py"


def _load_script():
    spec = importlib.util.spec_from_file_location("table33_example", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


T33 = _load_script()

# Pinned from the full run (exact DP, every point certified). Per row (eps1, eps2):
# on-off chargings; per inductance: final storage voltage V, next-step power uW,
# weight saved mg.
PINNED = {
    (0.01, 10.0): (2, {56e-9: (17.421627, 84.849756, 0.825751), 550e-9: (17.525431, 60.000689, 0.599997)}),
    (0.01, 1.0): (2, {56e-9: (14.087873, 124.702894, 0.626486), 550e-9: (17.525431, 60.000689, 0.599997)}),
    (0.001, 1.0): (3, {56e-9: (14.087873, 124.702894, 1.626486), 550e-9: (17.525431, 60.000689, 1.599997)}),
    (0.001, 0.1): (4, {56e-9: (12.251623, 143.052499, 2.534738), 550e-9: (17.525431, 60.000689, 2.599997)}),
}


def _check_rows(rows, pairs):
    assert len(rows) == 2 * len(pairs)
    for row in rows:
        key = (row["eps1_rad"], row["eps2_rad_s"])
        assert key in pairs
        charges, per_l = PINNED[key]
        us, power_uw, saved_mg = per_l[row["inductance_H"]]
        assert row["onoff_status"] == row["recovery_status"] == "optimal"
        assert row["onoff_charges"] == charges
        assert row["onoff_power_uW"] == pytest.approx(200.0 * charges, rel=1e-12)
        assert row["recovery_charges"] == 1
        assert row["final_us_V"] == pytest.approx(us, abs=1e-5)
        assert row["recovery_power_uW"] == pytest.approx(power_uw, abs=1e-5)
        assert row["weight_saved_mg"] == pytest.approx(saved_mg, abs=1e-5)
        # weight saved is the section 3.4 formula on the row's own powers
        mass_kg = T33.INDUCTORS["56nH" if row["inductance_H"] == 56e-9 else "550nH"][1]
        assert row["weight_saved_mg"] == pytest.approx(
            ((row["onoff_power_uW"] - row["recovery_power_uW"]) * 1e-6 / 200.0 - mass_kg) * 1e6)


def _check_csv(path, n):
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        got = list(reader)
    assert reader.fieldnames == T33.COLUMNS
    assert len(got) == n
    for r in got:  # every number parses back as a plain float (no numpy reprs)
        for col in ("onoff_power_uW", "recovery_power_uW", "weight_saved_mg", "final_us_V",
                    "thesis_recovery_power_uW", "thesis_weight_saved_mg"):
            float(r[col])


def test_weight_saved_formula_reproduces_the_thesis_550nH_column():
    # section 3.4: (P_onoff - P_recovery) / 200 W/kg - inductor mass, on the thesis's own powers
    for i, (p_rec, saved) in enumerate(T33.THESIS["550nH"]):
        mg = T33.weight_saved_kg(T33.THESIS_ONOFF_UW[i] * 1e-6, p_rec * 1e-6, 1.1e-6) * 1e6
        assert mg == pytest.approx(saved, abs=0.006)


def test_quick_study_pins_the_first_row(tmp_path):
    rows, ok, line = T33.generate(quick=True, out=tmp_path)
    assert ok and line.startswith("3/3 points solved and verified")
    assert (tmp_path / "table33.png").stat().st_size > 10_000
    _check_csv(tmp_path / "table33.csv", 2)
    table = T33.text_table(rows)
    assert "84.8" in table and "42" in table and "60.0" in table
    _check_rows(rows, [(0.01, 10.0)])
    # the thesis's numbers ride along with pzc's
    assert [(r["thesis_recovery_power_uW"], r["thesis_weight_saved_mg"]) for r in rows] == [(42, 0.92), (33, 0.73)]


def test_onoff_minimum_agrees_with_the_milp():
    # the first row's on-off optimum by HiGHS (edge-flow MILP) = the exact enumeration: 2 chargings
    spec = pzc.load(ROOT / "examples" / "table33.pzs")
    milp = pzc.compile(spec, task="onoff", backend="highs")
    exact = pzc.compile(spec, task="onoff", backend="enumerate")
    assert milp.status == exact.status == "optimal" and milp.checked and exact.checked
    assert milp.charges == exact.charges == 2
    assert milp.energy_J == pytest.approx(exact.energy_J, rel=1e-9)


@pytest.mark.slow
def test_full_table33(tmp_path):
    rows, ok, _ = T33.generate(quick=False, out=tmp_path)
    assert ok
    _check_csv(tmp_path / "table33.csv", 8)
    _check_rows(rows, list(PINNED))
    # which rows reproduce the thesis (see the spec's comments): 56 nH rows 2-4 within 0.3 uW
    for r in rows:
        close = abs(r["recovery_power_diff_uW"]) < 0.5
        assert close == (r["inductance_H"] == 56e-9 and r["row"] > 1)
    assert [r["onoff_power_uW"] for r in rows[::2]] == T33.THESIS_ONOFF_UW


def test_sweep_csv_writes_numpy_floats_as_numbers():
    # metrics.next_step_power_W arrives as numpy.float64; the sweep CSV wrote its repr
    # ("np.float64(...)") before pzc/study/output.py converted floats with float()
    import numpy as np

    from pzc.study.output import csv_text

    text = csv_text([{"point": 0, "metrics.next_step_power_W": np.float64(8.5e-05)}])
    assert text.splitlines()[1] == "0,8.5e-05"

"""Smoke test of the benchmark scripts: their --quick paths run in-process on tiny
instances and every back end agrees with the hand-written direct-highspy reference.

No timing is asserted (speed is measured by the benchmarks, never by tests).
"""
import io
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCH))

import onoff_scaling  # noqa: E402
import formulations  # noqa: E402
import mode_formulations  # noqa: E402
import receding_reuse  # noqa: E402
import auto_choice  # noqa: E402


def _console():
    from rich.console import Console

    return Console(file=io.StringIO(), width=200)


def test_reference_plant_matches_given_model_and_pzc_resampling():
    # at the given 0.1 ms the reference uses the thesis matrices as they are
    A, B = onoff_scaling.reference_plant(1e-4)
    assert np.allclose(A, onoff_scaling.A_GIVEN) and np.allclose(B, onoff_scaling.B_GIVEN)
    # two steps of 50 us equal one step of 0.1 ms (the resampling is an exact ZOH)
    A2, B2 = onoff_scaling.reference_plant(5e-5)
    assert np.allclose(A2 @ A2, onoff_scaling.A_GIVEN, rtol=1e-9, atol=1e-12)
    assert np.allclose(A2 @ B2 + B2, onoff_scaling.B_GIVEN, rtol=1e-9, atol=1e-12)
    # and pzc's own resampling of the generated spec gives the same plant
    import pzc.pipeline as api

    inst = onoff_scaling.Instance(160, 0.12, "loose")
    compiled = api.build(api.loads(inst.spec_text()))
    Ar, Br = onoff_scaling.reference_plant(inst.sample)
    assert np.allclose(compiled.switched.actuators[0].plant.A, Ar, rtol=1e-9, atol=1e-12)
    assert np.allclose(compiled.switched.actuators[0].plant.B, Br, rtol=1e-9, atol=1e-12)


def test_onoff_scaling_quick_agrees_with_reference():
    out = onoff_scaling.main(["--quick", "--tolerances", "loose", "--repeats", "1",
                              "--no-memory", "--time-limit", "20"], console=_console())
    assert out["disagreements"] == 0
    assert len(out["records"]) == 2  # N = 20, 40 at one angle
    for rec in out["records"]:
        ref = rec["reference"]
        assert ref["status"] == "optimal"
        for backend, run in rec["runs"].items():
            if run["status"] in ("refused", "unavailable"):
                assert backend == "enumerate" or run["status"] == "unavailable"
                continue
            assert run["status"] == "optimal", (backend, run["message"])
            assert run["agrees"] is True, (backend, run["objective_J"], ref["objective_J"])
            assert run["charges"] == ref["charges"]
            assert run["extra"]["checked"]
    summary = {(s["N"], s["backend"]) for s in out["summary"]}
    assert (20, "highs") in summary and (40, "reference") in summary


def test_formulations_quick_agree_and_lp_bounds_below_optimum():
    out = formulations.main(["--quick", "--time-limit", "20"], console=_console())
    assert out["disagreements"] == 0
    (rec,) = out["records"]
    ref = rec["reference"]["objective_J"]
    for name, row in rec["variants"].items():
        assert row["status"] == "optimal", name
        assert row["objective_J"] == pytest.approx(ref, rel=1e-6)
        assert row["lp_J"] is not None and row["lp_J"] <= row["objective_J"] * (1 + 1e-9)
    assert {"edgeflow/condensed", "pairwise/sparse"} <= set(rec["variants"])


def test_mode_formulations_quick_agree_with_the_exact_dp():
    # N = 8 at 0.25 ms (2 ms horizon), maximise final us: the reference formulation and
    # one big-M variant, 2 s per MILP; every answer is checked against the DP certificate
    out = mode_formulations.main(["--quick", "--instances", "max_us", "--dp-repeats", "0",
                                  "--variants", "pairwise/hull,edgeflow/bigm",
                                  "--reference", "pairwise/hull"], console=_console())
    assert out["disagreements"] == 0
    (rec,) = out["records"]
    dp = rec["dp"]
    assert dp["status"] == "optimal" and dp["certified"]
    assert dp["objective"] == pytest.approx(4.669315, abs=1e-5)
    for name, row in rec["variants"].items():
        assert row["agrees"] is True, name
        assert row["lp"] is not None and row["lp"] >= dp["objective"] - 1e-6  # a maximisation
        if row["status"] == "optimal":
            assert row["objective"] == pytest.approx(dp["objective"], rel=1e-6)
    assert {s["variant"] for s in out["summary"]} == {"pairwise/hull", "edgeflow/bigm", "exact DP"}


def test_receding_reuse_quick_same_decisions(capsys):
    out = receding_reuse.main(["--quick"])
    assert out["disagreements"] == 0 and out["resolves"] == 22
    assert out["ratio"] > 0 and "ratio text/reuse" in capsys.readouterr().out


def test_osqp_penalty_quick_is_consistent_with_highs():
    # 4 random on-off tasks + table21 loose: no osqp answer beats HiGHS or fails the
    # independent check, and the summary has both methods for every class
    pytest.importorskip("osqp")
    import osqp_penalty

    out = osqp_penalty.main(["--quick"], console=_console())
    assert out["bugs"] == 0
    assert len(out["records"]) == 5
    assert {(s["class"], s["method"]) for s in out["summary"]} >= {
        ("thesis", "faithful"), ("thesis", "improved"), ("all", "faithful"), ("all", "improved")}
    for rec in out["records"]:
        assert rec["highs"]["status"] == "optimal"
        for m in ("faithful", "improved"):
            assert rec[m]["status"] in ("feasible", "error")
            if rec[m]["status"] == "feasible":
                assert rec[m]["checked"]
                assert rec[m]["objective"] >= rec["highs"]["objective"] * (1 - 1e-7)
    loose = next(r for r in out["records"] if r["task"] == "table21:loose")
    assert loose["improved"]["objective"] == pytest.approx(loose["highs"]["objective"], rel=1e-7)


def test_auto_choice_smoke_agrees_and_picks_the_exact_search_on_small_tasks(capsys):
    out = auto_choice.main(["--steps", "12", "--error-steps", "8"])
    assert out["disagreements"] == 0
    rows = out["energy"]["rows"] + out["error"]["rows"]
    assert all(r["agree"] and r["auto"] == "enumerate" for r in rows)
    assert "crossover" in capsys.readouterr().out

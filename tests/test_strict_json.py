"""Strict JSON (RFC 8259) everywhere: no Infinity/NaN; a non-finite number becomes null
with a ``KEY_reason`` beside it (pzc.report.strict_json, README "JSON contract")."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pzc.report.strict_json import dumps, strict
from conftest import run_cli


def _reject(token):
    raise ValueError(f"non-standard JSON token {token}")


def strict_loads(text: str):
    """json.loads that fails on Infinity, -Infinity and NaN, as JavaScript, Rust and Go do."""
    return json.loads(text, parse_constant=_reject)


def test_non_finite_numbers_become_null_with_their_reason():
    doc = strict({"gap": math.inf, "low": -np.inf, "x": np.float64("nan"), "ok": np.int64(3)})
    assert doc == {"gap": None, "gap_reason": "+inf", "low": None, "low_reason": "-inf",
                   "x": None, "x_reason": "nan", "ok": 3}


def test_a_reason_the_producer_gave_is_kept():
    doc = strict({"final_error": math.inf, "final_error_reason": "infeasible: no sequence"})
    assert doc == {"final_error": None, "final_error_reason": "infeasible: no sequence"}


def test_entries_of_lists_name_their_positions():
    doc = strict({"reach": [0.1, math.inf], "rows": np.array([[1.0, np.nan], [-np.inf, 2.0]]),
                  "nested": [{"v": math.inf}]})
    assert doc["reach"] == [0.1, None] and doc["reach_reason"] == "+inf at [1]"
    assert doc["rows"] == [[1.0, None], [None, 2.0]]
    assert doc["rows_reason"] == "nan at [0][1], -inf at [1][0]"
    assert doc["nested"] == [{"v": None, "v_reason": "+inf"}]


def test_dumps_refuses_nothing_and_writes_no_constant():
    text = dumps({"a": (1, 2.5), "b": {np.int64(2): math.nan}, "c": None})
    assert strict_loads(text) == {"a": [1, 2.5], "b": {"2": None, "2_reason": "nan"}, "c": None}
    with pytest.raises(TypeError):
        dumps({"x": object()})


def test_infeasible_compile_json_is_strict():
    """The issue's reproducer: `--task too_short --json` printed `Infinity` (the MIP gap
    of a solve without an incumbent)."""
    code, out, _ = run_cli("compile", "--backend", "highs", "examples/two_actuators.pzs", "--task", "too_short",
                             "--json")  # HiGHS's mip_gap of a solve without a solution is +inf
    assert code == 1
    assert "Infinity" not in out and "NaN" not in out
    doc = strict_loads(out)
    assert doc["status"] == "infeasible"
    assert doc["solver_info"]["mip_gap"] is None and doc["solver_info"]["mip_gap_reason"]
    assert doc["solver_info"]["mip_gap_reason"].startswith("no gap")

"""The IR text form (pzc/ir/text.py) on hand-made models: each row form, the number
format, names outside blocks, the quadratic part, and `--emit x.ir` writing it."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from conftest import EXAMPLES, run_cli
from golden_ir import GOLDEN
from pzc.ir import INF, IRModel, Scaling, VarKind
from pzc.ir.text import num, to_text


def small_model() -> IRModel:
    ir, _ = IRModel(name="m").add_vars("z", (1, 2), VarKind.BINARY, 0, 1, "test")
    ir, _ = ir.add_vars("x", 1, VarKind.CONTINUOUS, -INF, INF, "test")
    rows = sp.csr_matrix(np.array([[1.0, 1.0, 0], [0, -2.5, 1e-13], [0, 0, 3.0], [1, 0, 1], [0, 0, 0]]))
    ir, _ = ir.add_rows("r", rows[:3], [1, -INF, 0.5], [1, 4, INF], "test")
    ir, _ = ir.add_rows("s", rows[3:], [-1, -INF], [2, INF], "test")
    ir = ir.add_objective(np.array([0.0, -0.0, 2.0]), constant=-0.0)
    return ir.add_quadratic(sp.csr_matrix(([4.0, 1.0, 1.0], ([2, 0, 2], [2, 2, 0])), shape=(3, 3)))


def test_rows_print_in_their_four_forms_with_sorted_terms():
    text = to_text(small_model())
    assert "\nrows\n  r[0]: +1 z[0,0] +1 z[0,1] = 1\n" in text
    assert "  r[1]: -2.5 z[0,1] +1e-13 x[0] <= 4\n" in text
    assert "  r[2]: +3 x[0] >= 0.5\n" in text
    assert "  s[0]: -1 <= +1 z[0,0] +1 x[0] <= 2\n" in text
    assert "  s[1]: 0 free\n" in text
    assert "  x[0] continuous [-inf, inf]\n" in text


def test_objective_constant_linear_and_every_q_entry_in_row_major_order():
    text = to_text(small_model())
    tail = text.split("\nobjective min\n", 1)[1].splitlines()
    assert tail == ["  constant 0", "  linear", "    +2 x[0]", "  quadratic (1/2 x'Qx)",
                    "    +1 z[0,0]*x[0]", "    +1 x[0]*z[0,0]", "    +4 x[0]*x[0]", "scaling none"]


def test_number_format_is_fixed_and_has_no_negative_zero():
    assert [num(v) for v in (-0.0, 0.1 + 0.2, 1e-300, -INF, 2 ** 0.5)] == [
        "0", "0.3", "1e-300", "-inf", "1.41421356237"]


def test_scale_factors_and_unblocked_variables_are_named():
    ir = small_model()
    ir = ir.__class__(**{**ir.__dict__, "var_blocks": ir.var_blocks[:1],
                         "scaling": Scaling(np.array([1.0, 2.0, 0.5]), np.full(5, 4.0), 0.25)})
    text = to_text(ir)
    assert "  x#2 continuous [-inf, inf] scale 0.5\n" in text
    assert "  s[0]: -1 <= +1 z[0,0] +1 x#2 <= 2 scale 4\n" in text
    assert text.endswith("scaling obj_scale 0.25")


def test_emit_ir_writes_the_golden_text(tmp_path):
    path = tmp_path / "step.ir"
    code, out, err = run_cli("compile", EXAMPLES / "brief.pzs", "--emit", path)
    assert code == 0, err
    header, _, text = path.read_text(encoding="utf-8").partition("\nmodel ")
    assert "model " + text == (GOLDEN / "brief.step.ir").read_text(encoding="utf-8")
    assert header.startswith("# pzc model of task 'step'")  # tests/test_raw_models.py pins it

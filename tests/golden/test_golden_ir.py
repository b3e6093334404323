"""Golden IR texts: the reformulation of every example task and of each pass, pinned.

Each file in tests/golden is ``pzc.ir.text.to_text`` of one model (the layout is in that
module's docstring): every variable with its kind, bounds and column scale, every row
with its coefficients (``%.12g``) and row scale, the objective, the passes. What the
files are and which model each comes from: ``golden_ir.py``.

- ``<example>.<task>.ir``: ``pzc.pipeline.build`` of every task of ``examples/*.pzs`` with the
  default lowering options (``<example>.<task>.note``: the lowering note of a task no
  MILP expresses).
- ``pass.<family>.<label>.ir``: one pass on ``small/levels.pzs`` or ``small/modes.pzs``,
  the IR it receives and the IR it returns.

A change to any coefficient, bound, kind, row order, scale factor or pass fails here
with the unified diff; only a move of a number's last printed digit (relative 1e-10,
``snapshots.same_up_to_round_off``: another numpy/scipy release's round-off) passes. When the change is intended, regenerate and review the diff:

    python -m pytest tests/golden --bless -s

(files no longer produced are deleted). Commit the rewritten files with the change that
caused them.
"""
from __future__ import annotations

import pytest

from golden_ir import GOLDEN, example_goldens, pass_goldens, stored_goldens
from snapshots import differences, failure_message, same_up_to_round_off, write

HOW_TO_BLESS = "python -m pytest tests/golden --bless -s"
MAX_TOTAL_BYTES = 5_000_000


def _check(current: dict[str, str], suffix_filter, bless: bool, capsys) -> None:
    stored = {n: t for n, t in stored_goldens().items() if suffix_filter(n)}
    if bless:
        diffs = write(GOLDEN, stored, current, same_up_to_round_off)
        with capsys.disabled():
            print("".join(diffs.values()), end="")
            print(f"\n{len(diffs)} golden file(s) rewritten")
        return
    diffs = differences(stored, current, same_up_to_round_off)
    assert not diffs, failure_message(diffs, HOW_TO_BLESS)


def _is_pass_file(name: str) -> bool:
    return name.startswith("pass.")


def test_every_example_task_lowers_to_its_golden_ir(bless, capsys):
    _check(example_goldens(), lambda n: not _is_pass_file(n), bless, capsys)


def test_each_pass_on_a_small_model_gives_its_golden_in_and_out(bless, capsys):
    _check(pass_goldens(), _is_pass_file, bless, capsys)


def test_every_example_task_has_a_golden_and_they_stay_small():
    from golden_ir import example_specs

    tasks = {f"{stem}.{t}" for stem, spec in example_specs() for t in spec.tasks}
    stored = stored_goldens()
    assert {n.rsplit(".", 1)[0] for n in stored if not _is_pass_file(n)} == tasks
    assert sum(len(t.encode()) for t in stored.values()) < MAX_TOTAL_BYTES


@pytest.mark.parametrize("name", ["pass.levels.scaling.ir", "pass.modes.scaling.ir"])
def test_the_scaled_models_record_their_scale_factors(name):
    text = (GOLDEN / name).read_text(encoding="utf-8")
    out = text.split("== out ==\n", 1)[1]
    assert "scaling obj_scale " in out and " scale " in out.split("\nrows\n", 1)[1]


def test_round_off_passes_and_a_real_change_fails():
    stored = "row r0 [-1e+30, 0.0251327412287]: 1.00000000001*x[0] + 2*w[3,1]\n"
    assert same_up_to_round_off(stored, stored.replace("0.0251327412287", "0.0251327412288"))
    assert not same_up_to_round_off(stored, stored.replace("0.0251327412287", "0.0251327413287"))  # 4e-9
    assert not same_up_to_round_off(stored, stored.replace("w[3,1]", "w[3,2]"))  # a name
    assert not same_up_to_round_off(stored, stored.replace("2*w", "3*w"))
    assert not same_up_to_round_off(stored, stored + "row r1 [0, 1]: x[0]\n")

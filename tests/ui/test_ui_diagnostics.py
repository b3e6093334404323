"""UI tests: bad specs and the diagnostics a user sees for them.

Each ``tests/ui/<case>.pzs`` carries its expected diagnostics inline (the convention is
in tests/ui/README.md: ``# error[CODE]: text`` on the line a diagnostic points at, or a
``#   ^^^ error[CODE]: text`` line under it for the column and width) and, beside it,
``<case>.stderr``: the exact stderr of ``pzc check`` (or the ``#$ pzc ...`` command the
case names) run in process from the repository root. A case passes when the command
exits 2 with nothing on stdout, every diagnostic printed is one the annotations expect
and vice versa, and stderr equals the snapshot byte for byte.

After an intended change of a message, regenerate the snapshots and review the diff:

    python -m pytest tests/ui --bless -s
"""
from __future__ import annotations

import pytest

from conftest import run_cli
from snapshots import unified_diff
from ui_cases import all_cases, parse_stderr, unmatched

CASES = all_cases()
HOW_TO_BLESS = "python -m pytest tests/ui --bless -s"


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_case_reports_its_inline_diagnostics(case, bless, capsys):
    code, out, err = run_cli(*case.argv)
    assert (code, out) == (2, ""), f"pzc {' '.join(case.argv)} exited {code}\n{out}{err}"
    missing, extra = unmatched(case.expected, parse_stderr(err))
    assert not missing and not extra, (
        "expected but not reported:\n  " + "\n  ".join(map(str, missing))
        + "\nreported but not annotated:\n  " + "\n  ".join(map(str, extra)) + f"\n\n{err}")
    stored = case.stderr_path.read_text(encoding="utf-8") if case.stderr_path.exists() else None
    if bless:
        if stored != err:
            case.stderr_path.write_text(err, encoding="utf-8")
            with capsys.disabled():
                print(unified_diff(case.stderr_path.name, stored, err), end="")
        return
    assert stored == err, (f"{case.stderr_path.name} differs:\n"
                           f"{unified_diff(case.stderr_path.name, stored, err)}\n"
                           f"If intended, regenerate: {HOW_TO_BLESS}")


def test_there_are_enough_cases_and_no_stale_snapshots(bless):
    from ui_cases import UI

    assert len(CASES) >= 40
    stale = [p for p in UI.glob("*.stderr") if p.stem not in {c.name for c in CASES}]
    if bless:  # the snapshot of a deleted case goes with it
        for p in stale:
            p.unlink()
        stale = []
    assert not stale, f"snapshots without a case: {[p.name for p in stale]}"
    assert all(c.expected for c in CASES), [c.name for c in CASES if not c.expected]


def test_annotations_pin_line_column_width_code_and_text(tmp_path):
    from ui_cases import Rendered, read_case

    path = tmp_path / "case.pzs"
    path.write_text("#$ pzc compile --task t\n#! error[E-argument]: no position\n"
                    "actuator a {     # error[E-missing-field]: has no 'gain'\n"
                    "    gain 1 V\n#        ^^^ error[E-dimension]: wrong unit\n#! warning[W-x]: y\n")
    case = read_case(path)
    assert case.argv == ("compile", str(path), "--task", "t")
    assert [(e.line, e.column, e.width, e.code) for e in case.expected] == [
        (0, None, None, "E-argument"), (3, None, None, "E-missing-field"), (4, 10, 3, "E-dimension"),
        (0, None, None, "W-x")]
    caret = case.expected[2]
    hit = Rendered(4, 10, "error", "E-dimension", "wrong unit for gain", 3)
    assert caret.matches(hit)
    for wrong in (dict(column=9), dict(width=2), dict(line=5), dict(code="E-unit"),
                  dict(message="unit for gain")):
        assert not caret.matches(Rendered(**{**hit.__dict__, **wrong})), wrong
    missing, extra = unmatched(case.expected[1:3], [hit])
    assert missing == [case.expected[1]] and extra == []

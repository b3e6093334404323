"""Every `--json` output validates against the JSON Schema pzc ships for its command
(pzc/report/schema/*.json, `pzc schema COMMAND`), and is strict JSON (no Infinity/NaN).

The default run covers every branch of each schema (level and mode circuits, optimal,
infeasible with a diagnosis, the weighted error, the exact DP's certificate, a robust
design); the other example tasks run under `-m slow`."""
from __future__ import annotations

import json
import re

import jsonschema
import pytest

from conftest import EXAMPLES, run_cli
from pzc.report.schemas import schema, schema_names

#: (spec, task) whose compile --json the default run validates: one per schema branch
FAST_COMPILES = {("brief", "step"), ("table21", "strict"), ("table21", "too_short"), ("bimorph", "volts"),
                 ("two_actuators", "too_short"), ("error", "settle"), ("recovery_dynamic", "dynamic"),
                 ("tripod", "outer"), ("receding", "minus4")}


def _reject(token):
    raise ValueError(f"non-standard JSON token {token}")


def validated(command: str, text: str) -> dict:
    """The document, parsed strictly and validated against the command's schema."""
    doc = json.loads(text, parse_constant=_reject)
    jsonschema.validate(doc, schema(command), cls=jsonschema.Draft202012Validator)
    return doc


def example_tasks() -> list:
    out = []
    for spec in sorted(EXAMPLES.glob("*.pzs")):
        for task in re.findall(r"^task\s+(\w+)", spec.read_text(encoding="utf-8"), flags=re.M):
            marks = () if (spec.stem, task) in FAST_COMPILES else (pytest.mark.slow,)
            out.append(pytest.param(spec.stem, task, marks=marks, id=f"{spec.stem}.{task}"))
    return out


@pytest.mark.parametrize("command", schema_names())
def test_every_schema_is_a_valid_draft_2020_12_schema(command):
    jsonschema.Draft202012Validator.check_schema(schema(command))


def test_schema_command_prints_the_shipped_file():
    code, out, _ = run_cli("schema", "compile")
    assert code == 0 and json.loads(out) == schema("compile")
    code, _, err = run_cli("schema", "nonsense")
    assert code == 2 and "invalid choice" in err


@pytest.mark.parametrize("spec, task", example_tasks())
def test_compile_json_of_every_example_task(spec, task):
    code, out, err = run_cli("compile", EXAMPLES / f"{spec}.pzs", "--task", task, "--json")
    assert code in (0, 1), err
    doc = validated("compile", out)
    assert doc["task"] == task


def test_a_robust_design_validates(tmp_path):
    """The `robust` branch of the compile schema on a small robust task (the examples'
    robust tasks take minutes: they run under -m slow)."""
    from test_progress import SMALL_ROBUST

    (tmp_path / "small.pzs").write_text(SMALL_ROBUST, encoding="utf-8")
    code, out, err = run_cli("compile", tmp_path / "small.pzs", "--json")
    assert code == 0, err
    assert validated("compile", out)["robust"]["status"] == "robust"


def test_the_schema_rejects_what_breaks_the_contract():
    """The schema is a contract, not a formality: a missing field, an unknown field, a
    bad status and a string where a number belongs are all refused."""
    code, out, _ = run_cli("compile", EXAMPLES / "brief.pzs", "--json")
    good = validated("compile", out)
    broken = [{k: v for k, v in good.items() if k != "energy_J"}, {**good, "surprise": 1},
              {**good, "status": "solved"}, {**good, "objective": "4e-7"}]
    for doc in broken:
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(doc, schema("compile"), cls=jsonschema.Draft202012Validator)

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


def _quick_sensing(tmp_path) -> str:
    """examples/sensing.pzs at 16 steps instead of 25 and with 100 Monte Carlo runs per
    task instead of 20000: documents with every key of the schedule schema, in a second
    (the full example runs under -m slow)."""
    text = (EXAMPLES / "sensing.pzs").read_text(encoding="utf-8")
    text = re.sub(r"montecarlo\s+\d+", "montecarlo 100", re.sub(r"steps\s+25", "steps 16", text))
    path = tmp_path / "sensing.pzs"
    path.write_text(text, encoding="utf-8")
    return str(path)


OTHER_COMMANDS = [
    pytest.param("power", ["power.pzs", "--name", "thesis"], id="power.thesis"),
    pytest.param("power", ["power.pzs", "--name", "sharing"], id="power.sharing"),
    pytest.param("power", ["power.pzs", "--name", "implied"], id="power.implied"),
    pytest.param("gait", ["tripod.pzs", "--name", "slow"], id="gait.slow"),
    pytest.param("gait", ["tripod.pzs", "--name", "fast"], id="gait.fast"),
    pytest.param("lqr", ["table21.pzs", "--task", "loose"], id="lqr.loose"),
    pytest.param("simulate", ["receding.pzs", "--task", "plus2"], id="simulate.plus2"),
    pytest.param("simulate", ["receding.pzs", "--task", "minus4"], id="simulate.minus4", marks=pytest.mark.slow),
    pytest.param("simulate", ["receding_recovery.pzs", "--task", "plus2"], id="simulate.recovery_plus2",
                 marks=pytest.mark.slow),
    pytest.param("schedule", ["QUICK_SENSING", "--task", "single"], id="schedule.single"),
    pytest.param("schedule", ["QUICK_SENSING", "--task", "two"], id="schedule.two", marks=pytest.mark.slow),
    pytest.param("schedule", ["sensing.pzs", "--task", "single"], id="schedule.single_full",
                 marks=pytest.mark.slow),
]


@pytest.mark.parametrize("command, args", OTHER_COMMANDS)
def test_json_of_the_other_commands(command, args, tmp_path):
    spec = _quick_sensing(tmp_path) if args[0] == "QUICK_SENSING" else EXAMPLES / args[0]
    code, out, err = run_cli(command, spec, *args[1:], "--json")
    assert code in (0, 1), err
    validated(command, out)


def test_sweep_json(tmp_path):
    code, out, err = run_cli("sweep", EXAMPLES / "brief.pzs", "task.step.horizon=1.5ms,2ms", "--workers", "1",
                             "--out", tmp_path / "rows.csv", "--json")
    assert code == 0, err
    assert validated("sweep", out)["points"] == 2

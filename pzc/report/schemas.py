"""The JSON Schemas (draft 2020-12) of what ``--json`` prints, one per command, shipped as
package data (``pzc/report/schema/COMMAND.json``) and printed by ``pzc schema COMMAND``.
tests/test_json_schema.py validates every example's output against them."""
from __future__ import annotations

import json
from importlib import resources


def schema_names() -> list[str]:
    """The commands that have a schema, sorted."""
    folder = resources.files("pzc.report") / "schema"
    return sorted(p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json"))


def schema_text(command: str) -> str:
    """The schema of ``pzc COMMAND --json`` as its file's text; KeyError for a command
    without one."""
    if command not in schema_names():
        raise KeyError(command)
    return (resources.files("pzc.report") / "schema" / f"{command}.json").read_text(encoding="utf-8")


def schema(command: str) -> dict:
    return json.loads(schema_text(command))

"""The one JSON encoder of everything pzc writes (``--json`` of every command, tables,
study summaries): strict RFC 8259, which has no Infinity and no NaN.

The convention (README, "JSON contract"): a number that is not finite is written as
``null``, and the object holding it gets a string ``KEY_reason`` beside it. A reason the
producer already put there (e.g. ``"final_error_reason": "infeasible: no sequence"``) is
kept; otherwise it names the value (``"+inf"``, ``"-inf"``, ``"nan"``). Inside a list the
entry becomes ``null`` and the list's key gets the reason with the entries' positions,
e.g. ``"reach_reason": "+inf at [1]"``. So a reader never meets a non-standard token and
can always tell a missing number from one that was infinite.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import PurePath
from typing import Any

REASON_SUFFIX = "_reason"


def dumps(document: Any, indent: int | None = 2) -> str:
    """``document`` as strict JSON text (numpy values become plain numbers)."""
    return json.dumps(strict(document), indent=indent, allow_nan=False)


def strict(document: Any) -> Any:
    """A copy of ``document`` made of dicts, lists, strings, finite numbers, booleans and
    None, non-finite numbers replaced by ``null`` with their reasons (module docstring)."""
    value, _ = _walk(_plain(document), "")
    return value


def _walk(value: Any, position: str) -> tuple[Any, list[str]]:
    """(strict value, the non-finite entries found below a list, as "+inf at [i]")."""
    if isinstance(value, float) and not math.isfinite(value):
        return None, [f"{_name(value)}{' at ' + position if position else ''}"]
    if isinstance(value, dict):
        return _walk_object(value), []
    if isinstance(value, list):
        out, found = [], []
        for i, item in enumerate(value):
            strict_item, below = _walk(item, f"{position}[{i}]")
            out.append(strict_item)
            found += below
        return out, found
    return value, []


def _walk_object(obj: dict) -> dict:
    out = {}
    for key, value in obj.items():
        strict_value, found = _walk(value, "")
        out[key] = strict_value
        reason_key = f"{key}{REASON_SUFFIX}"
        if found and reason_key not in obj:
            out[reason_key] = ", ".join(found) if isinstance(value, list) else found[0]
    return out


def _name(value: float) -> str:
    return "nan" if math.isnan(value) else ("+inf" if value > 0 else "-inf")


def _plain(value: Any) -> Any:
    """Plain Python containers and scalars: numpy arrays and scalars, tuples, paths and
    dataclasses converted; anything else that is a number becomes a float."""
    if value is None or isinstance(value, (bool, str, int, float)):
        return value
    if isinstance(value, dict):
        return {_key(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [_plain(v) for v in value]
    if isinstance(value, PurePath):
        return str(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _plain(dataclasses.asdict(value))
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return _plain(value.tolist())
    if hasattr(value, "__float__"):
        return float(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _key(key: Any) -> str:
    if isinstance(key, str):
        return key
    if hasattr(key, "item"):
        key = key.item()
    return json.dumps(key) if not isinstance(key, str) else key

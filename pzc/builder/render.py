"""A keyword argument of a block -> its ``.pzs`` lines (docs/python.md lists the forms).

Values are written as in a file: a str is the field's text (``"1 nF"``, ``"0.3 rad +-
0.03 rad"``, ``"64151 / (s^2 + 14*s + 40350)"``), a number is a plain number, a pint
quantity becomes ``MAGNITUDE UNIT``. The fields a block repeats take a dict (or a list)
whose items each become one line; the item is returned with the line so a diagnostic
can point at that item of the Python literal.
"""
from __future__ import annotations

import math
from numbers import Real

#: plural spellings of repeatable keywords
PLURAL = {"levels": "level", "edges": "edge", "nodes": "node", "modes": "mode", "finals": "final",
          "weights": "weight", "sensors": "sensor", "limits": "limit", "actuators": "actuator",
          "disturbances": "disturbance"}


def text(value) -> str:
    """One value as .pzs text: a str as written, a number, a pint quantity."""
    if isinstance(value, str):
        return value.strip()
    if isinstance(value, bool):
        raise TypeError("a truth value is not a field value")
    if isinstance(value, Real):
        number = float(value)
        if not math.isfinite(number):
            raise ValueError("the number is not finite")
        return str(int(number)) if number == int(number) and abs(number) < 1e15 else repr(number)
    if _is_quantity(value):
        return _quantity_text(value)
    raise TypeError(f"cannot write a {type(value).__name__} as a field value")


def _is_quantity(value) -> bool:
    return all(hasattr(value, attr) for attr in ("magnitude", "units", "dimensionality"))


def _quantity_text(q) -> str:
    """``MAGNITUDE UNIT`` with the unit in the language's spelling (``^``, ``Ohm``, ``u`` for
    micro, which pint 0.25 writes as the micro sign µ and pint 0.26 as the Greek letter μ)."""
    unit = format(q.units, "~C").replace("**", "^").replace("Ω", "Ohm").replace("µ", "u").replace("μ", "u")
    return f"{text(float(q.magnitude))} {unit}".strip()


def _pair(value) -> str:
    """``TARGET +- TOLERANCE`` from a 2-tuple, else the value's text."""
    if isinstance(value, tuple) and len(value) == 2:
        return f"{text(value[0])} +- {text(value[1])}"
    return text(value)


def _array(value) -> str:
    if isinstance(value, str):
        return value.strip()
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_array(v) for v in value) + "]"
    return text(value)


def _items(value):
    """(item key, item value) of a dict or a list/tuple."""
    if isinstance(value, dict):
        return list(value.items())
    if isinstance(value, (list, tuple)):
        return list(enumerate(value))
    raise TypeError("expected a dict or a list")


def _named_lines(key: str, value, write) -> list[tuple[str, object]]:
    """One ``key NAME ...`` line per dict item (a str item of a list is a whole line)."""
    if isinstance(value, str):
        return [(f"{key} {value.strip()}", None)]
    out = []
    for item, v in _items(value):
        out.append((f"{key} {v.strip()}" if isinstance(item, int) and isinstance(v, str)
                    else f"{key} {item} {write(v)}".rstrip(), item))
    return out


def _edge(v) -> str:
    if isinstance(v, str):
        return v.strip()
    source, target, kind = v
    return f"{source} -> {target} {kind}"


def _mode(v) -> str:
    """(kind, statements): statements a dict node -> expression, or a list of texts."""
    kind, statements = (v, ()) if isinstance(v, str) else v
    if isinstance(statements, dict):
        parts = [f"{node} = {text(e)}" for node, e in statements.items()]
    elif isinstance(statements, str):
        parts = [statements]
    else:
        parts = [text(s) for s in statements]
    return f"{kind} {{ {', '.join(parts)} }}".replace("{  }", "{ }")


def _one_line(key: str, value, write) -> str:
    """``key a V, b V`` from a dict (start, states, robust settings) or the text."""
    if isinstance(value, dict):
        return f"{key} " + ", ".join(f"{k} {write(v)}" for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return f"{key} " + ", ".join(text(v) for v in value)
    return f"{key} {text(value)}"


def _family(value) -> str:
    if isinstance(value, str):
        return f"family {{ {value.strip()} }}"
    parts = [f"{sig} {text(lo)} .. {text(hi)}" for sig, (lo, hi) in value.items()]
    return "family { " + "; ".join(parts) + " }"


def field_lines(key: str, value) -> list[tuple[str, object]]:
    """The .pzs lines of keyword argument ``key=value`` with the item each came from."""
    key = PLURAL.get(key, key)
    if key == "edge":
        if isinstance(value, str):
            return [(value.strip(), None)]
        return [(_edge(v), i) for i, v in _items(value)]
    if key in ("level", "final", "weight", "sensor", "limit"):
        return _named_lines(key, value, _pair)
    if key == "node":
        if isinstance(value, (list, tuple)):
            return [(f"node {v}", i) for i, v in enumerate(value)]
        return _named_lines(key, value, lambda v: "" if v is None else text(v))
    if key == "mode":
        return _named_lines(key, value, _mode)
    if key == "next":
        return _named_lines(key, value, lambda v: "-> " + (v if isinstance(v, str) else ", ".join(v)))
    if key == "window" and isinstance(value, tuple) and len(value) == 2:
        return [(f"window {text(value[0])} .. {text(value[1])}", None)]
    if key in ("start", "states", "robust", "solar", "battery", "gait"):  # one line, items by ", "
        if value is True:
            return [(key, None)]
        return [(_one_line(key, value, _pair), None)]
    if key == "family":
        return [(_family(value), None)]
    if key in ("A", "B"):
        return [(f"{key} {_array(value)}", None)]
    if key in ("actuator", "disturbance") and isinstance(value, (list, tuple)):
        return [(f"{key} {text(v)}", i) for i, v in enumerate(value)]
    if isinstance(value, tuple) and len(value) == 2:
        return [(f"{key} {_pair(value)}", None)]
    return [(f"{key} {text(value)}", None)]

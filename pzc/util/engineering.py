"""Engineering notation for numbers with units (400 nJ, 1.2 mJ): used by the text
report, the figures and the automaton's DOT labels, so it sits below all of them."""
from __future__ import annotations

import math


def si_prefix(magnitude: float, micro: str = "\u00b5") -> tuple[float, str]:
    """(scale, prefix) of engineering notation for ``magnitude``: 4e-07 -> (1e-9, "n");
    0 and non-finite values -> (1, "")."""
    scale, prefix = 1.0, ""
    if magnitude == 0 or not math.isfinite(magnitude):
        return scale, prefix
    for s, p in [(1e-15, "f"), (1e-12, "p"), (1e-9, "n"), (1e-6, micro), (1e-3, "m"), (1.0, "")]:
        if abs(magnitude) >= s:
            scale, prefix = s, p
    return scale, prefix


def format_si(value: float, unit: str, micro: str = "u") -> str:
    """Engineering notation: 4e-07 J -> '400 nJ' (``micro``: the prefix of 1e-6; the
    text report writes "u", the notebook tables and figures "µ")."""
    if value == 0 or not math.isfinite(value):
        return f"{value:g} {unit}"
    scale, prefix = si_prefix(value, micro)
    return f"{value / scale:.4g} {prefix}{unit}"

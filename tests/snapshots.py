"""Snapshot files shared by tests/golden (IR texts) and tests/ui (rendered diagnostics):
compare the current text with the stored one, or rewrite it and show the diff."""
from __future__ import annotations

import difflib
import math
import re
from pathlib import Path
from typing import Callable, Optional

MAX_DIFF_LINES = 80  # per file in a failure message; `--bless` prints them whole


def unified_diff(name: str, stored: str | None, current: str | None) -> str:
    """The diff from the stored text to the current one (``None``: the file is absent)."""
    lines = difflib.unified_diff((stored or "").splitlines(keepends=True),
                                 (current or "").splitlines(keepends=True),
                                 fromfile=f"a/{name}" if stored is not None else "/dev/null",
                                 tofile=f"b/{name}" if current is not None else "/dev/null")
    return "".join(line if line.endswith("\n") else line + "\n\\ No newline at end of file\n"
                   for line in lines)


Same = Callable[[str, str], bool]

#: an indexed name or shape (``w[3,1]``, ``z[20, 2]``): compared character for character
INDEXED = re.compile(r"[A-Za-z_]\w*\[[^\]\n]*\]")
#: a number as the IR text prints it (``%.12g``), outside names
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\w.])")


def same_up_to_round_off(stored: str, current: str, rel: float = 1e-10) -> bool:
    """Equal texts, except that numbers may differ in their last printed digit: ``%.12g``
    of the same coefficient computed by another numpy/scipy release (a different BLAS or
    expm path) can move the 12th significant digit. Names (indices included), kinds, row
    order, counts and every other character must be identical."""
    if stored == current:
        return True
    (names_a, rest_a), (names_b, rest_b) = _split(stored), _split(current)
    if names_a != names_b or NUMBER.sub("#", rest_a) != NUMBER.sub("#", rest_b):
        return False
    return all(math.isclose(float(x), float(y), rel_tol=rel, abs_tol=1e-300)
               for x, y in zip(NUMBER.findall(rest_a), NUMBER.findall(rest_b)))


def _split(text: str) -> tuple[list, str]:
    return INDEXED.findall(text), INDEXED.sub("@", text)


def _equal(a: Optional[str], b: Optional[str], same: Optional[Same]) -> bool:
    if a is None or b is None or same is None:
        return a == b
    return same(a, b)


def differences(stored: dict[str, str], current: dict[str, str], same: Optional[Same] = None) -> dict[str, str]:
    """name -> unified diff for every file that is new, gone or changed (``same``: when two
    texts count as equal; default: character for character)."""
    return {name: unified_diff(name, stored.get(name), current.get(name))
            for name in sorted(set(stored) | set(current))
            if not _equal(stored.get(name), current.get(name), same)}


def write(directory: Path, stored: dict[str, str], current: dict[str, str],
          same: Optional[Same] = None) -> dict[str, str]:
    """Make ``directory`` hold exactly ``current`` (among the names ``stored`` lists);
    returns the diffs of what changed."""
    diffs = differences(stored, current, same)
    for name in diffs:
        path = directory / name
        if name in current:
            path.write_text(current[name], encoding="utf-8")
        else:
            path.unlink()
    return diffs


def failure_message(diffs: dict[str, str], how_to_bless: str) -> str:
    """What changed, each diff cut to MAX_DIFF_LINES, and how to accept the change."""
    parts = [f"{len(diffs)} snapshot(s) differ: {', '.join(diffs)}"]
    for diff in diffs.values():
        lines = diff.splitlines()
        cut = lines[:MAX_DIFF_LINES]
        if len(lines) > len(cut):
            cut.append(f"... {len(lines) - len(cut)} more diff lines")
        parts.append("\n".join(cut))
    parts.append(f"If the change is intended, review it and regenerate: {how_to_bless}")
    return "\n".join(parts)

"""Snapshot files shared by tests/golden (IR texts) and tests/ui (rendered diagnostics):
compare the current text with the stored one, or rewrite it and show the diff."""
from __future__ import annotations

import difflib
from pathlib import Path

MAX_DIFF_LINES = 80  # per file in a failure message; `--bless` prints them whole


def unified_diff(name: str, stored: str | None, current: str | None) -> str:
    """The diff from the stored text to the current one (``None``: the file is absent)."""
    lines = difflib.unified_diff((stored or "").splitlines(keepends=True),
                                 (current or "").splitlines(keepends=True),
                                 fromfile=f"a/{name}" if stored is not None else "/dev/null",
                                 tofile=f"b/{name}" if current is not None else "/dev/null")
    return "".join(line if line.endswith("\n") else line + "\n\\ No newline at end of file\n"
                   for line in lines)


def differences(stored: dict[str, str], current: dict[str, str]) -> dict[str, str]:
    """name -> unified diff for every file that is new, gone or changed."""
    return {name: unified_diff(name, stored.get(name), current.get(name))
            for name in sorted(set(stored) | set(current)) if stored.get(name) != current.get(name)}


def write(directory: Path, stored: dict[str, str], current: dict[str, str]) -> dict[str, str]:
    """Make ``directory`` hold exactly ``current`` (among the names ``stored`` lists);
    returns the diffs of what changed."""
    diffs = differences(stored, current)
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

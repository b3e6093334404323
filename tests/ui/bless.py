"""Regenerate the UI snapshots (tests/ui/*.stderr) and print their unified diff.

    python tests/ui/bless.py            # rewrite, print the diff
    python tests/ui/bless.py --check    # print the diff only; exit 1 if any differs

Same as ``python -m pytest tests/ui --bless -s``, except that it does not check the
inline annotations (the test does). Snapshots of deleted cases are removed.
"""
from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parents[1]), str(HERE.parent), str(HERE)]

from conftest import run_cli  # noqa: E402
from snapshots import differences, write  # noqa: E402
from ui_cases import UI, all_cases  # noqa: E402


def main(argv: list[str]) -> int:
    stored = {p.name: p.read_text(encoding="utf-8") for p in sorted(UI.glob("*.stderr"))}
    current = {c.stderr_path.name: run_cli(*c.argv)[2] for c in all_cases()}
    diffs = differences(stored, current) if "--check" in argv else write(UI, stored, current)
    sys.stdout.write("".join(diffs.values()))
    print(f"{len(diffs)} of {len(current)} snapshot(s) "
          f"{'differ' if '--check' in argv else 'rewritten'}", file=sys.stderr)
    return 1 if diffs and "--check" in argv else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

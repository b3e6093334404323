"""Regenerate the golden IR texts of tests/golden and print their unified diff.

    python tests/golden/bless.py          # rewrite, print the diff, exit 0
    python tests/golden/bless.py --check  # print the diff only; exit 1 if any file differs

Same as ``python -m pytest tests/golden --bless -s``. Review the diff before committing:
every changed coefficient, bound or row is a change of the reformulation.
"""
from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parents[1]), str(HERE.parent), str(HERE)]

from golden_ir import GOLDEN, all_goldens, stored_goldens  # noqa: E402
from snapshots import differences, write  # noqa: E402


def main(argv: list[str]) -> int:
    stored, current = stored_goldens(), all_goldens()
    if "--check" in argv:
        diffs = differences(stored, current)
    else:
        diffs = write(GOLDEN, stored, current)
    sys.stdout.write("".join(diffs.values()))
    total = sum(len(t.encode()) for t in current.values())
    print(f"{len(diffs)} of {len(current)} golden file(s) {'differ' if '--check' in argv else 'rewritten'}"
          f" ({total / 1e6:.2f} MB in all)", file=sys.stderr)
    return 1 if diffs and "--check" in argv else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

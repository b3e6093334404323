"""Every code block of README.md and docs/*.md runs as written (issue 15 item 6).

Per page, the ``python`` blocks run in order as one script in a fresh process (so that
``if __name__ == "__main__":`` and Dask's worker processes behave as for a user who pastes
them into a file), in a temporary directory holding the shipped examples as ``examples/``.
Each ``sh`` block's `pzc ...` commands run in process (pzc.cli.main) in such a directory,
in order, and must exit 0 (or the code of an ``<!-- exit N: REASON -->`` line before the
block: a documented failure; a block that runs `pzc examples --copy` starts in an empty
directory). A python block after ``<!-- script: NAME.py -->`` is a whole script and runs
alone as NAME.py (slow: a parallel sweep starts Dask). Skipped, each with its reason (``pytest -rs`` lists them):
blocks of other languages and untagged fences (spec text, output samples, C, JSON, config),
shell lines that are not `pzc` commands (installs, test runs, benchmarks), and blocks after
an explicit ``<!-- norun: REASON -->`` line. Long pages are ``slow``: the default run
executes the tutorial and README's python, ``-m slow`` every other block."""
from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from conftest import ROOT

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: what the default (fast) run executes: the tutorial's blocks and README's python; -m slow the rest
FAST = {"tutorial.md", "README.md:python"}
FENCE = re.compile(r"^(?P<indent> *)```(?P<lang>[\w+-]*)[^\n]*\n(?P<code>.*?)^(?P=indent)```", re.M | re.S)
NORUN = re.compile(r"<!--\s*norun:\s*(?P<reason>.*?)\s*-->\s*$")
#: `<!-- exit 1: REASON -->`: the block's pzc commands exit 0 or this code (a documented failure)
EXIT = re.compile(r"<!--\s*exit (?P<code>\d):\s*(?P<reason>.*?)\s*-->\s*$")
#: `<!-- script: NAME.py -->`: a python block that is a whole script: it runs alone (slow: Dask)
SCRIPT = re.compile(r"<!--\s*script:\s*(?P<name>[\w.-]+\.py)\s*-->\s*$")
RUNS = ("python", "sh")


@dataclass(frozen=True)
class Block:
    page: Path
    line: int
    lang: str
    code: str
    skip: str  # why it does not run; "" when it runs
    exits: tuple = (0,)  # the exit codes its pzc commands may end with
    script: str = ""  # a whole script of its own, run alone under this file name

    @property
    def name(self) -> str:
        return f"{self.page.name}:{self.line}"


def blocks(page: Path) -> list[Block]:
    text = page.read_text(encoding="utf-8")
    found = []
    for m in FENCE.finditer(text):
        before = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        marker, lang = NORUN.search(before), m.group("lang")
        skip = (f"marked: {marker.group('reason')}" if marker
                else "" if lang in RUNS else f"a {lang or 'plain'} sample (spec text, output, C, JSON or config), not code to run")
        code = "\n".join(line[len(m.group("indent")):] for line in m.group("code").splitlines())
        exit_, script = EXIT.search(before), SCRIPT.search(before)
        found.append(Block(page, text[:m.start()].count("\n") + 1, lang, code, skip,
                           (0, int(exit_.group("code"))) if exit_ else (0,), script.group("name") if script else ""))
    return found


ALL = [b for page in PAGES for b in blocks(page)]


def commands(code: str) -> tuple[list[list[str]], list[str]]:
    """The `pzc` commands of a shell block (continuations joined, comments and `&&` split),
    and the other commands, which the test does not run."""
    run, other = [], []
    for line in code.replace("\\\n", " ").splitlines():
        words = shlex.split(line, comments=True)
        while words:
            end = words.index("&&") if "&&" in words else len(words)
            (run if words[0] == "pzc" else other).append(words[:end])
            words = words[end + 1:]
    return run, other


def slow_unless_fast(page: Path, lang: str):
    return () if {page.name, f"{page.name}:{lang}"} & FAST else (pytest.mark.slow,)


@contextlib.contextmanager
def examples_dir(tmp_path: Path, copy: bool = True):
    """``tmp_path`` as the working directory, with the shipped examples in ``examples/``
    (unless not ``copy``: for a block that copies them itself)."""
    from pzc.util.examples import copy_to

    if copy:
        copy_to(tmp_path / "examples")
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        yield tmp_path
    finally:
        os.chdir(cwd)


def python_script(page: Path) -> str:
    """The page's python blocks in order, as one script (blocks marked ``script:`` apart)."""
    return "\n\n".join(f"# {b.name}\n{b.code}" for b in blocks(page)
                       if b.lang == "python" and not b.skip and not b.script)


def run_script(name: str, script: str, tmp_path: Path) -> None:
    """``script`` as the file ``name`` in a fresh Python process, in an examples directory:
    exit 0 and no traceback (Dask's workers print theirs on stderr)."""
    with examples_dir(tmp_path):
        (tmp_path / name).write_text(script, encoding="utf-8")
        env = {**os.environ, "MPLBACKEND": "agg"}
        proc = subprocess.run([sys.executable, name], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=1200)
    assert proc.returncode == 0, f"{name}:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    assert "Traceback" not in proc.stderr and "RuntimeError" not in proc.stderr, proc.stderr[-5000:]


PY_PAGES = [pytest.param(p, id=p.name, marks=slow_unless_fast(p, "python")) for p in PAGES if python_script(p)]


@pytest.mark.parametrize("page", PY_PAGES)
def test_python_blocks_run_as_a_script(page, tmp_path):
    run_script("page.py", python_script(page), tmp_path)


SCRIPTS = [pytest.param(b, id=f"{b.name}:{b.script}", marks=pytest.mark.slow) for b in ALL if b.script]


@pytest.mark.parametrize("block", SCRIPTS)
def test_whole_script_blocks_run_alone(block, tmp_path):
    """The parallel sweeps: a script with the `if __name__ == "__main__":` guard, in its own
    process as a user runs it (Dask's worker processes import it again)."""
    run_script(block.script, block.code, tmp_path)


SH = [pytest.param(b, id=b.name, marks=slow_unless_fast(b.page, "sh")) for b in ALL if b.lang == "sh"]


@pytest.mark.parametrize("block", SH)
def test_shell_blocks_pzc_commands_exit_0(block, tmp_path):
    from pzc.cli import main

    if block.skip:
        pytest.skip(f"{block.name}: {block.skip}")
    run, other = commands(block.code)
    if not run:
        pytest.skip(f"{block.name}: no pzc command (not run: {'; '.join(map(shlex.join, other))})")
    with examples_dir(tmp_path, copy=not any(words[1:3] == ["examples", "--copy"] for words in run)):
        for words in run:
            out, err = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(words[1:])
            assert code in block.exits, f"{block.name}: `{shlex.join(words)}` exited {code}\n{err.getvalue()[-3000:]}"


OTHERS = [pytest.param(b, id=b.name) for b in ALL if b.skip and b.lang != "sh"]


@pytest.mark.parametrize("block", OTHERS)
def test_blocks_that_do_not_run_say_why(block):
    """Listed, so that `pytest -rs` shows every block that does not run and why."""
    pytest.skip(f"{block.name}: {block.skip}")


def test_the_runner_sees_every_runnable_block():
    """The fence pattern finds every fence (none left unparsed) and the runnable kinds."""
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        fences = len(re.findall(r"^ *```", text, re.M))
        assert fences == 2 * len(blocks(page)), page.name
    assert {b.lang for b in ALL} >= {"python", "sh"}


UNGUARDED_SWEEP = '''from pzc.study import sweep

print(sweep("examples/brief.pzs", ["task.step.final.theta.target=0.1rad,0.2rad"], workers=2))
'''


@pytest.mark.slow
def test_a_script_without_the_guard_says_so(tmp_path):
    """The api.md sweep pasted without `if __name__ == "__main__":`: one line per worker and
    one RuntimeError naming the guard, not a dozen bootstrapping tracebacks."""
    with examples_dir(tmp_path):
        (tmp_path / "unguarded.py").write_text(UNGUARDED_SWEEP, encoding="utf-8")
        proc = subprocess.run([sys.executable, "unguarded.py"], cwd=tmp_path, capture_output=True, text=True,
                              timeout=600, env={**os.environ, "MPLBACKEND": "agg"})
    assert proc.returncode == 1 and proc.stdout == ""
    assert len(re.findall(r"^RuntimeError: Nanny failed to start", proc.stderr, re.M)) == 1
    assert "bootstrapping phase" not in proc.stderr
    assert proc.stderr.count("pzc: a parallel map (sweep, Monte Carlo) started at the top level") in (1, 2)  # a worker
    assert proc.stderr.rstrip().endswith('call it under `if __name__ == "__main__":` (docs/api.md, '
                                         '"Parameter studies")')

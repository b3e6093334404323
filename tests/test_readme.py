"""The README's sample outputs are what pzc prints: every ```` ``` ```` block that starts
with ``$ pzc ...`` is run (in process) and compared line by line, ignoring only the
timings; the spec the README shows before its first sample gives the same report."""
from __future__ import annotations

import re
import shlex

import pytest

from conftest import ROOT, run_cli

README = ROOT / "README.md"
TIMES = re.compile(r"\d+(\.\d+)? s\b")


def blocks(text: str) -> list[str]:
    """The bodies of the fenced code blocks, in order."""
    return re.findall(r"^```[^\n]*\n(.*?)^```", text, flags=re.M | re.S)


def samples() -> list[tuple[str, str]]:
    """(command line after ``$ ``, the output shown below it) of each sample block."""
    out = []
    for body in blocks(README.read_text(encoding="utf-8")):
        first, _, rest = body.partition("\n")
        if first.startswith("$ pzc "):
            out.append((first[2:], rest))
    return out


def without_timings(text: str) -> list[str]:
    return [TIMES.sub("<time> s", line) if line.lstrip().startswith("time:") else line
            for line in text.rstrip("\n").splitlines()]


def test_the_readme_has_samples():
    assert [cmd for cmd, _ in samples()] == ["pzc compile examples/brief.pzs"]


@pytest.mark.parametrize("command, shown", samples(), ids=[cmd for cmd, _ in samples()])
def test_sample_output_is_what_pzc_prints(command, shown):
    code, out, err = run_cli(*shlex.split(command)[1:])
    assert code == 0, err
    assert without_timings(out) == without_timings(shown)


def test_the_first_spec_gives_the_sample_report(tmp_path):
    """The spec of "A first spec" is the task `examples/brief.pzs` runs, so its report
    is the sample below it."""
    spec, = [b for b in blocks(README.read_text(encoding="utf-8")) if b.startswith("actuator leg {")]
    (tmp_path / "first.pzs").write_text(spec, encoding="utf-8")
    (_, shown), = samples()
    code, out, err = run_cli("compile", tmp_path / "first.pzs")
    assert code == 0, err
    assert without_timings(out) == without_timings(shown)

"""Progress on stderr when it is a terminal, nothing when it is piped (issue 16, item 2):
pzc.util.progress, and the long commands that report through it (solves, robust rounds,
sweeps, receding steps, schedules)."""
from __future__ import annotations

import contextlib
import fcntl
import io
import os
import pty
import struct
import sys
import termios

import pytest

from conftest import ROOT
from pzc.util.progress import activity, progress_bar


@contextlib.contextmanager
def terminal():
    """sys.stderr on a pseudo-terminal meanwhile (set inside the test: pytest's capture
    resets sys.stderr after fixtures); yields a function reading what reached it."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 160, 0, 0))  # 160 columns
    stream = os.fdopen(slave, "w", encoding="utf-8")
    os.set_blocking(master, False)
    saved, sys.stderr = sys.stderr, stream

    def shown() -> str:
        stream.flush()
        chunks = []
        while True:
            try:
                chunk = os.read(master, 65536)
            except (BlockingIOError, OSError):
                break
            if not chunk:
                break
            chunks.append(chunk)
        return b"".join(chunks).decode("utf-8", "replace")

    try:
        yield shown
    finally:
        sys.stderr = saved
        stream.close()
        os.close(master)


def test_an_activity_is_one_line_with_what_it_is_doing():
    with terminal() as shown:
        with activity("robust design") as say:
            say("round 1/10")
            with activity("solving sim (highs)"):
                pass
            say("round 2/10")
        text = shown()
    assert "robust design: round 2/10" in text
    assert "robust design: round 1/10 › solving sim (highs)" in text


def test_a_bar_counts_the_items():
    with terminal() as shown:
        with progress_bar(label="sweep") as on_done:
            for i in range(3):
                on_done(i + 1, 3, {})
        assert "3/3" in shown()


def test_nothing_when_stderr_is_not_a_terminal(monkeypatch):
    piped = io.StringIO()
    monkeypatch.setattr(sys, "stderr", piped)
    with activity("robust design") as say, progress_bar() as on_done:
        say("round 1")
        assert on_done is None
    assert piped.getvalue() == ""


def test_a_compile_on_a_terminal_shows_its_solve(capsys):
    from pzc.cli import main

    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        with terminal() as shown:
            assert main(["compile", "--backend", "highs", "examples/brief.pzs"]) == 0
            assert "solving step (highs)" in shown()
    finally:
        os.chdir(cwd)
    assert capsys.readouterr().out.startswith("task step: optimal")  # stdout: the report alone


SMALL_ROBUST = """
actuator leg { inertia 1.4e-12 kg*m^2 +- 10 %  damping 3.4e-11 N*m*s/rad +- 10 %
               stiffness 3.2e-6 N*m/rad +- 10 %  gain 8e-8 N*m/V  capacitance 1 nF }
circuit onoff { supply 20 V level off 0 V level on 20 V off -> on charge on -> off drain }
task small { actuator leg circuit onoff sample 0.1 ms horizon 1 ms
             final theta 0.2 rad +- 0.05 rad minimize energy robust samples 50 }
"""


def test_the_robust_loop_shows_its_rounds_and_their_solves():
    import pzc
    import pzc.pipeline as api

    with terminal() as shown:
        assert pzc.compile(api.loads(SMALL_ROBUST), "small").robust["status"] == "robust"
        text = shown()
    assert "robust design: round 1/10, 0 worst case(s) › solving small (highs)" in text
    assert "robust design: round 1: searching for violating systems" in text

"""The front of the pipeline: a .pzs file or text -> the checked ``semantic.model.Spec``.

Its own module so that `pzc check` (and an editor's check on every edit) loads only
the parse and analyse stages, none of the lowering, the solvers or the report
(:mod:`pzc.pipeline` re-exports both functions)."""
from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

from pzc.semantic import model
from pzc.semantic.analyser import analyse


def load(path: str | Path) -> model.Spec:
    """Read and check a .pzs file (``-``: standard input, named ``<stdin>`` in
    diagnostics); raises PzcError with positioned diagnostics."""
    import os

    from pzc.diagnostics import expect_type
    from pzc.grammar.source import read_spec

    expect_type(path, (str, os.PathLike), "pzc.load(path)", "the path of a .pzs file (str or os.PathLike)",
                "for .pzs text in a string use pzc.loads(text)")
    return loads(*read_spec(path))


def check_line(path: str | Path) -> str:
    """`pzc check`'s answer for a file that passes: what it declares (``path`` as given;
    ``-`` named as read, ``<stdin>``)."""
    spec = load(path)
    name = spec.file if str(path) == "-" else path
    return (f"{name}: ok — {len(spec.actuators)} actuator(s), {len(spec.circuits)} circuit(s), "
            f"{len(spec.tasks)} task(s): {', '.join(spec.tasks) or '-'}")


def loads(source: str, file: str = "<string>") -> model.Spec:
    """Check .pzs text given as a string."""
    from pzc.diagnostics import expect_type

    expect_type(source, str, "pzc.loads(source)", "the .pzs text as a str",
                "to read a file use pzc.load(path); decode bytes first (text.decode('utf-8'))")
    expect_type(file, str, "pzc.loads(file=...)", "the name diagnostics give the text, a str")
    t0 = time.perf_counter()
    spec = analyse(source, file)
    return replace(spec, parse_s=time.perf_counter() - t0)

"""`pzc graph`: the Graphviz DOT text of a task's automaton or of a circuit's."""
from __future__ import annotations

from typing import Optional

from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError, suggest
from pzc.task.from_levels import is_level_task


def dot_from_file(path, circuit: Optional[str] = None, task: Optional[str] = None) -> str:
    """`pzc graph`: :func:`spec_dot` of the spec file at ``path`` (``-``: standard input)."""
    import pzc.pipeline as api

    return spec_dot(api.load(path), circuit, task)


def render_dot(text: str, path) -> None:
    """The DOT ``text`` drawn by Graphviz's ``dot`` into ``path`` (the extension picks the
    format; ``.dot`` is the text itself), written atomically. Without ``dot`` on PATH a
    usage error says so (the DOT text itself needs no Graphviz)."""
    import shutil
    import subprocess
    from pathlib import Path

    from pzc.diagnostics import UsageError
    from pzc.outputs import write_bytes

    fmt = Path(path).suffix.lstrip(".").lower()
    if fmt == "dot":
        return write_bytes(path, text.encode("utf-8"))
    program = shutil.which("dot")
    if program is None:
        raise UsageError(f"--output {path}: drawing the graph needs Graphviz's `dot` program, "
                         "which is not on PATH (install graphviz, or leave out --output for the DOT text)")
    drawn = subprocess.run([program, f"-T{fmt}"], input=text.encode("utf-8"), capture_output=True, check=False)
    if drawn.returncode != 0:
        raise UsageError(f"--output {path}: dot failed: {drawn.stderr.decode(errors='replace').strip()}")
    write_bytes(path, drawn.stdout)


def spec_dot(spec, circuit: Optional[str] = None, task: Optional[str] = None) -> str:
    """A task's automaton, built through api.build so that per-task errors are positioned
    diagnostics (the task named, else the first that uses ``circuit``, else the first);
    without tasks a level circuit's, with equal capacitances for computed levels."""
    import pzc.pipeline as api
    from pzc.semantic.model import Electrical
    from pzc.task.automaton import build_automaton, to_dot
    from pzc.task.dot import to_dot_modes

    if circuit and not task:  # a task using that circuit gives capacitances and costs
        task = next((t.name for t in spec.tasks.values() if t.circuit == circuit), None)
    if (task or not circuit) and spec.tasks:
        compiled = api.build(spec, api.pick_task(spec, task).name)
        if not is_level_task(compiled.switched):
            return to_dot_modes(compiled.switched)
        t = compiled.task
        return to_dot(build_automaton(spec.circuits[t.circuit], spec.actuators[t.actuator].electrical,
                                      t.sample, t.energy))
    name = circuit or next(iter(spec.circuits), None)
    if name not in spec.circuits:
        raise PzcError(Diagnostic(Code.UNKNOWN_NAME, f"no circuit named '{name}'", text=str(name),
                                  help=suggest(str(name), spec.circuits)))
    chosen = spec.circuits[name]
    if not hasattr(chosen, "levels"):
        raise PzcError(Diagnostic(Code.MISSING_FIELD, f"circuit '{name}' has modes: drawing it needs "
                                  "a task that uses it (capacitances come from the actuators)",
                                  chosen.span, help="add a task, or pass --task"))
    return to_dot(build_automaton(chosen, Electrical(capacitance=chosen.components.storage), 1.0))

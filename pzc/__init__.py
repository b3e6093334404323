"""pzc: energy-optimal switching control of piezoelectric (capacitive) actuators.

Public API (see docs/api.md):
    load(path) / loads(text)   -> checked Spec (raises PzcError with positions)
    compile(spec_or_path, task=None, backend="highs") -> Result (solved and re-verified)
    build(spec, task) / solve(compiled, backend)       -> the two halves of compile
"""
from pzc.diagnostics import Diagnostic, PzcError, Span

__version__ = "0.1.0"


def __getattr__(name):  # import the pipeline on first use: `import pzc` stays light
    if name in ("load", "loads", "compile", "build", "solve", "finish", "Compiled"):
        import pzc.api as api

        return getattr(api, name)
    if name == "Result":
        from pzc.report import Result

        return Result
    raise AttributeError(f"module 'pzc' has no attribute {name!r}")


__all__ = ["load", "loads", "compile", "build", "solve", "Result", "PzcError", "Diagnostic", "Span"]

"""pzc: energy-optimal switching control of piezoelectric (capacitive) actuators.

Public API (see docs/api.md):
    load(path) / loads(text)   -> checked Spec (raises PzcError with positions)
    compile(spec_or_path, task=None, backend="auto") -> Result (solved and re-verified;
                               "auto": the back end is chosen from the task, pzc.solvers.choose)
    build(spec, task) / solve(compiled, backend) / finish(...) -> the stages of compile
"""
from pzc.diagnostics import Diagnostic, PzcError, Span
from pzc.util.version import VERSION

__version__ = VERSION


def compile(spec, task=None, backend="auto", solve_options=None, lowering=None, diagnose=True):
    """Compile, solve, re-verify by independent simulation and return the Result
    (:func:`pzc.pipeline.compile`); a task with a ``robust`` line runs the robust design
    of thesis Fig 2.8 on top of the pipeline (:func:`pzc.analysis.robust_compile.compile_task`)."""
    from pzc.analysis.robust_compile import compile_task

    return compile_task(spec, task, backend, solve_options, lowering, diagnose)


def __getattr__(name):  # import each stage on first use: `import pzc` stays light
    if name in ("load", "loads"):  # the parse and analyse stages alone (pzc.pipeline's first)
        import pzc.semantic.load as front

        return getattr(front, name)
    if name in ("build", "solve", "finish", "Compiled"):
        import pzc.pipeline as pipeline

        return getattr(pipeline, name)
    if name == "Result":
        from pzc.report import Result

        return Result
    raise AttributeError(f"module 'pzc' has no attribute {name!r}")


__all__ = ["load", "loads", "compile", "build", "solve", "finish", "Compiled", "Result", "PzcError",
           "Diagnostic", "Span"]

"""pzc: energy-optimal switching control of piezoelectric (capacitive) actuators.

Public API (see docs/api.md):
    load(path) / loads(text)   -> checked Spec (raises PzcError with positions)
    compile(spec_or_path, task=None, backend="auto") -> Result (solved and re-verified;
                               "auto": the back end is chosen from the task, pzc.solvers.choose)
    build(spec, task) / solve(compiled, backend) / finish(...) -> the stages of compile
    Result: numpy arrays with a time vector (t, states, signals, input_V, node_V),
            plot(ax=None) -> matplotlib Figure, to_pandas(), _repr_html_, to_json()
Actuator/Circuit/Task/Power/Gait(name, **fields), spec(*blocks_or_paths) -> the same
            checked Spec from Python (docs/python.md); Actuator.from_control(sys, ...) and
            to_control(compiled) for python-control
A wrong-typed argument raises PzcError (E-api-argument) saying what was expected.
"""
from pzc.diagnostics import Diagnostic, PzcError, Span
from pzc.util.version import VERSION

__version__ = VERSION


def compile(spec, task=None, backend="auto", solve_options=None, lowering=None, diagnose=True):
    """Compile, solve, re-verify by independent simulation and return the Result
    (:func:`pzc.pipeline.compile`); a task with a ``robust`` line runs the robust design
    of thesis Fig 2.8 on top of the pipeline (:func:`pzc.analysis.robust_compile.compile_task`).
    A wrong-typed argument raises PzcError (E-api-argument) saying what was expected."""
    from pzc.analysis.robust_compile import compile_task
    from pzc.diagnostics import expect_type
    from pzc.lower import LoweringOptions
    from pzc.pipeline import expect_spec, expect_task_name
    from pzc.solvers import SolveOptions

    expect_spec(spec, "pzc.compile(spec)")
    expect_task_name(task, "pzc.compile(task=...)")
    expect_type(backend, str, "pzc.compile(backend=...)", 'a back end name, e.g. "auto" or "highs"')
    expect_type(solve_options, (SolveOptions, type(None)), "pzc.compile(solve_options=...)",
                "a pzc.solvers.SolveOptions or None")
    expect_type(lowering, (LoweringOptions, type(None)), "pzc.compile(lowering=...)",
                "a pzc.lower.LoweringOptions or None")
    expect_type(diagnose, bool, "pzc.compile(diagnose=...)", "True or False")

    return compile_task(spec, task, backend, solve_options, lowering, diagnose)


def __getattr__(name):  # import each stage on first use: `import pzc` stays light
    if name in ("load", "loads"):  # the parse and analyse stages alone (pzc.pipeline's first)
        import pzc.semantic.load as front

        return getattr(front, name)
    if name in ("build", "solve", "finish", "Compiled"):
        import pzc.pipeline as pipeline

        return getattr(pipeline, name)
    if name in ("Actuator", "Circuit", "Task", "Power", "Gait", "spec"):  # the Python builder
        import pzc.builder as builder

        return getattr(builder, name)
    if name == "to_control":
        from pzc.builder.control import to_control

        return to_control
    if name == "Result":
        from pzc.report import Result

        return Result
    raise AttributeError(f"module 'pzc' has no attribute {name!r}")


__all__ = ["load", "loads", "compile", "build", "solve", "finish", "Compiled", "Result", "PzcError",
           "Diagnostic", "Span", "Actuator", "Circuit", "Task", "Power", "Gait", "spec", "to_control"]

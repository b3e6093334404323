"""Which back ends a study can use, from their declared capabilities
(:data:`pzc.solvers.base.CAPABILITIES`), never from a list of names."""
from __future__ import annotations

from pzc.solvers import names_with


def ir_exact_backends() -> list[str]:
    """Back ends that translate the IR and prove their answers (the MILP solvers): they
    see every row of the lowered model, a robust design's scenario rows included."""
    return [n for n in names_with("exact") if n not in names_with("task")]


def task_exact_backends() -> list[str]:
    """Back ends that work on the task's structure and prove their answers (the exact DP)."""
    return [n for n in names_with("exact") if n in names_with("task")]


def robust_backend(task) -> tuple[str, str]:
    """(back end, why) for ``--backend auto`` on a robust design (thesis Fig 2.8): the
    rounds and the tolerance bisection re-solve the scenario rows on a MILP with node
    budgets, so the first exact IR back end that takes the objective."""
    from pzc.solvers import get_backend

    need = ("exact", "integer") + (("quadratic",) if task.objective.kind == "error" else ())
    name = next(n for n in names_with(*need, without=("task",)) if get_backend(n).available())
    return name, (f"auto: a robust design re-solves the worst cases' rows on a MILP with node "
                  f"budgets: {name}")

"""A study's plan: base spec + task + variations -> the checked spec of every point.

Variations combine as a cartesian product (the first varies slowest) or, zipped,
element by element: all of them, or in groups that are then combined by product. Every point's edited AST goes through the full semantic stage
(:class:`pzc.semantic.analyser.Analyser` on the edited tree, with the original source
for positions), so derived values (discretisation, computed levels) follow the varied
value, and a point the language rejects is reported before anything runs.
"""
from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Optional, Sequence, Union

from pzc.semantic import model
from pzc.semantic.analyser import Analyser
from pzc.diagnostics import Diagnostic, PzcError, Span, suggest
from pzc.grammar import ast
from pzc.grammar.parser import parse
from pzc.study import paths
from pzc.semantic.values import ARG_FILE, Written, arg_span, split_variation
from pzc.codes import Code


@dataclass(frozen=True)
class Variation:
    """One varied spec value: its path, where it points, the values as written and in SI."""

    path: str
    target: paths.Target
    written: tuple[Written, ...]
    si: tuple[Union[float, str], ...]
    argument: str = ""

    @property
    def unit(self) -> str:
        return self.target.si_unit

    @property
    def given(self) -> tuple[str, ...]:
        return tuple(w.text for w in self.written)

    def to_dict(self) -> dict:
        return {"path": self.path, "unit": self.unit, "kind": self.target.kind,
                "given": list(self.given), "si": list(self.si)}


@dataclass(frozen=True)
class Point:
    """One run of the study: the values it takes and the checked spec it solves."""

    index: int
    values: tuple[tuple[str, str, Union[float, str]], ...]  # (path, as given, SI)
    spec: model.Spec

    def label(self) -> str:
        return ", ".join(f"{p}={g}" for p, g, _ in self.values)


@dataclass(frozen=True)
class Study:
    file: str
    task: str
    variations: tuple[Variation, ...]
    groups: tuple[tuple[int, ...], ...]  # variations (by index) varied together
    points: tuple[Point, ...]
    base: model.Spec

    @property
    def zipped(self) -> bool:
        return any(len(g) > 1 for g in self.groups)

    @property
    def combine(self) -> str:
        """'product', 'zip' (all together) or 'groups' (zip groups, product across)."""
        if not self.zipped:
            return "product"
        return "zip" if len(self.groups) == 1 else "groups"


def _source(spec_path: Union[str, Path]) -> tuple[str, str]:
    """(text, name) of the spec file, or of standard input for ``-``."""
    from pzc.grammar.source import check_size, read_spec

    source, file = read_spec(spec_path)
    check_size(source, file)
    return source, file


def analyse_tree(tree: ast.Spec, source: str, file: str) -> model.Spec:
    """The semantic stage on an (edited) tree; spans point into ``source``."""
    return Analyser(source, file).spec(tree)


def variation_file(i: int, count: int) -> str:
    """Pseudo file name of the i-th variation argument (for rendering with carets)."""
    return ARG_FILE if count == 1 else f"<sweep argument {i + 1}>"


def argument_sources(arguments: Sequence[str]) -> dict[str, str]:
    """Pseudo file name -> argument text, so diagnostics can show the argument with carets."""
    return {variation_file(i, len(arguments)): a for i, a in enumerate(arguments)}


def make_variations(tree: ast.Spec, arguments: Sequence[str]) -> list[Variation]:
    out, seen = [], {}
    for i, arg in enumerate(arguments):
        text = split_variation(arg, variation_file(i, len(arguments)))
        target = paths.resolve(tree, text.path, text.path_span)
        key = (target.block, target.field, target.item, target.attrs)
        if key in seen:
            raise PzcError(Diagnostic(Code.SWEEP_PLAN, f"'{text.path}' is varied twice", text.path_span,
                                      text=text.path, expected="each spec value in one variation",
                                      help=f"the first is '{seen[key]}'; merge the two value lists"))
        seen[key] = text.path
        si = tuple(paths.check_value(target, w) for w in text.values)
        out.append(Variation(text.path, target, text.values, si, arg))
    return out


def _check_relevance(tree: ast.Spec, task: str, variations: list[Variation]) -> None:
    """A variation of a block the task does not use would give identical rows."""
    task_block = next(b for b in tree.blocks if b.kind == "task" and b.name.text == task)
    used = paths.names_used(task_block)
    for v in variations:  # e.g. task.strict.circuit=onoff,recovery brings 'recovery' in
        if v.target.block_kind == "task" and v.target.kind == "name":
            used |= {w.text for w in v.written}
    for i, v in enumerate(variations):
        t = v.target
        if t.block_kind == "task" and t.block_name != task:
            problem = f"the sweep solves task '{task}', not task '{t.block_name}'"
        elif t.block_kind != "task" and t.block_name not in used:
            problem = f"task '{task}' does not use {t.block_kind} '{t.block_name}'"
        else:
            continue
        span = arg_span(1, len(t.path) + 1, variation_file(i, len(variations)))
        raise PzcError(Diagnostic(Code.SWEEP_PLAN, f"{t.path} does not change the task: {problem}", span,
                                  text=t.path, expected=f"a value that task '{task}' uses",
                                  help=f"pick the task with --task {t.block_name}"
                                  if t.block_kind == "task" else ""))


Zip = Union[bool, Sequence[Sequence[str]]]


def zip_groups(variations: Sequence[Variation], zipped: Zip) -> tuple[tuple[int, ...], ...]:
    """Variations (by index) that vary together. ``zipped`` False: each alone (product);
    True: all together; a list of path groups: each group together, the rest alone."""
    n = len(variations)
    if zipped is True:
        return (tuple(range(n)),)
    if not zipped:
        return tuple((i,) for i in range(n))
    index = {v.path: i for i, v in enumerate(variations)}
    owner: dict[int, int] = {}
    groups: list[list[int]] = []
    for group in zipped:
        members = []
        for path in group:
            if path not in index:
                raise PzcError(Diagnostic(Code.SWEEP_PLAN, f"--zip-group names '{path}', which no variation varies",
                                          text=path, expected="one of: " + ", ".join(index),
                                          help=suggest(path, index)))
            if index[path] in owner:
                raise PzcError(Diagnostic(Code.SWEEP_PLAN, f"'{path}' is in two zip groups", text=path,
                                          expected="each varied path in at most one group"))
            owner[index[path]] = len(groups)
            members.append(index[path])
        groups.append(members)
    out, placed = [], set()
    for i in range(n):  # groups in the order of their first variation; the first varies slowest
        if i in placed:
            continue
        members = sorted(groups[owner[i]]) if i in owner else [i]
        placed.update(members)
        out.append(tuple(members))
    return tuple(out)


def combinations(variations: Sequence[Variation], zipped: Zip) -> list[tuple[int, ...]]:
    """Index tuples into each variation's values: the cartesian product over the zip
    groups (the first group varying slowest), element by element within a group."""
    axes = []
    for group in zip_groups(variations, zipped):
        lengths = {len(variations[i].written) for i in group}
        if len(lengths) > 1:
            sizes = ", ".join(f"{variations[i].path}: {len(variations[i].written)}" for i in group)
            raise PzcError(Diagnostic(Code.SWEEP_PLAN, f"zipped variations need equal lengths ({sizes})",
                                      expected="the same number of values in every zipped variation",
                                      help="drop --zip (or take the path out of its --zip-group) "
                                           "for the cartesian product"))
        axes.append((group, lengths.pop()))
    combos = []
    for ks in itertools.product(*(range(length) for _, length in axes)):
        combo = [0] * len(variations)
        for (group, _), k in zip(axes, ks):
            for i in group:
                combo[i] = k
        combos.append(tuple(combo))
    return combos


def plan(spec_path: Union[str, Path], variations: Sequence[str], task: Optional[str] = None,
         zipped: Zip = False) -> Study:
    """Parse the spec and the variations, and check every point of the study."""
    if not variations:
        raise PzcError(Diagnostic(Code.SWEEP_PLAN, "a sweep needs at least one variation",
                                  expected="PATH=VALUES, e.g. task.strict.horizon=1ms:3ms:0.5ms"))
    source, file = _source(spec_path)
    tree = parse(source, file)
    base = analyse_tree(tree, source, file)
    varied = make_variations(tree, variations)
    task = _pick_task(base, task, varied)
    _check_relevance(tree, task, varied)
    points = []
    for n, combo in enumerate(combinations(varied, zipped)):
        edited = tree
        values = []
        for v, k in zip(varied, combo):
            edited = paths.apply(edited, v.target, v.written[k])
            values.append((v.path, v.written[k].text, v.si[k]))
        label = ", ".join(f"{p}={g}" for p, g, _ in values)
        t0 = time.perf_counter()
        try:
            spec = replace(analyse_tree(edited, source, file), parse_s=time.perf_counter() - t0)
        except PzcError as err:
            raise PzcError([replace(d, message=f"{d.message} (sweep point {label})")
                            for d in err.diagnostics]) from None
        points.append(Point(n, tuple(values), spec))
    return Study(file, task, tuple(varied), zip_groups(varied, zipped), tuple(points), base)


def _pick_task(base: model.Spec, task: Optional[str], varied: list[Variation]) -> str:
    """--task, else the one task the variations name, else the first task."""
    from pzc.pipeline import pick_task

    if task is None:
        named = list(dict.fromkeys(v.target.block_name for v in varied if v.target.block_kind == "task"))
        if len(named) == 1 and named[0] in base.tasks:
            task = named[0]
    return pick_task(base, task).name

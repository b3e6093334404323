"""Output files of every command: checked before any work, written atomically.

A command that writes a file (a plot, a model, a table, a CSV) checks each path
first with :func:`check_output` — a supported extension and an existing, writable
directory — so a bad path is a usage error before a solve whose result would be
lost. The writers (:func:`write_text`, :func:`write_bytes`, :func:`save_figure`, or
:func:`atomic_path` for a library that writes by file name) write to a temporary
file beside the target and rename it into place when complete, so a failure or an
interrupt mid-write leaves no partial file.

Figures: every plot function of pzc draws on :func:`panels` (a
``matplotlib.figure.Figure`` of its own, or the caller's Axes) and returns the Figure,
saving it only when given a path (:func:`finish_figure`). None goes through pyplot or
calls ``matplotlib.use``: the process's backend (a notebook's inline one) is left alone,
and ``savefig`` picks a canvas by the file's format.

This module imports nothing heavy; matplotlib is imported inside the functions that use it.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator, Union

PathLike = Union[str, os.PathLike]

#: kinds of output and their extensions; "plot" is matplotlib's list (:func:`plot_formats`)
EXTENSIONS: dict[str, tuple[str, ...]] = {
    "model": (".lp", ".mps", ".ir"),
    "csv": (".csv",),
    "json": (".json",),
    "header": (".h",),
    "graph": (".svg", ".png", ".pdf", ".dot"),
}

#: what each kind holds, for the messages
DESCRIPTIONS = {"plot": "a plot", "model": "a model", "csv": "a CSV table", "json": "a JSON",
                "header": "a C header", "graph": "a drawn graph", "directory": "a directory of plots"}

#: matplotlib lists .pgf, but writing it needs a TeX installation: it would fail only
#: after the work is done, so it is not offered
_NEEDS_TEX = {".pgf"}


def stdout_abandoned() -> None:
    """The reader of stdout left (`pzc ... | head`): what is still to be written goes to the
    null device, so Python's final flush raises no second BrokenPipeError."""
    import sys

    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


class OutputPathError(ValueError):
    """An output path that cannot be written; the message names the option and the path."""


def plot_formats() -> tuple[str, ...]:
    """The file extensions matplotlib can save a figure as (with the dot), sorted."""
    from matplotlib.backend_bases import FigureCanvasBase

    found = {f".{ext.lower()}" for ext in FigureCanvasBase.get_supported_filetypes()}
    return tuple(sorted(found - _NEEDS_TEX))


def extensions(kind: str) -> tuple[str, ...]:
    return plot_formats() if kind == "plot" else EXTENSIONS[kind]


def check_output(path: PathLike, kind: str, option: str = "output") -> Path:
    """``path`` as a Path if a file of ``kind`` can be written there, else OutputPathError.

    ``kind`` is "plot", "model", "csv", "json", "header" (the extension must be one of
    :func:`extensions`) or "directory" (an existing writable directory, or one that can
    be created in an existing writable directory). Nothing is created here.
    """
    target = Path(os.fspath(path))
    where = f"{option} {os.fspath(path)!r}"
    if not os.fspath(path).strip():
        raise OutputPathError(f"{option}: expected a file name, got an empty string")
    if kind == "directory":
        return _check_directory(target, where)
    allowed = extensions(kind)
    suffix = target.suffix.lower()
    if suffix not in allowed:
        raise OutputPathError(f"{where}: {_suffix_problem(suffix, allowed)}; expected "
                              f"{DESCRIPTIONS[kind]} file ending in {', '.join(allowed)}")
    if target.is_dir():
        raise OutputPathError(f"{where}: is a directory; expected {DESCRIPTIONS[kind]} file name")
    _check_parent(target, where)
    return target


def _suffix_problem(suffix: str, allowed: tuple[str, ...]) -> str:
    from pzc.diagnostics import suggest

    if not suffix:
        return "the file name has no extension"
    hint = suggest(suffix, allowed)
    return f"{suffix!r} is not a supported format" + (f" ({hint})" if hint else "")


def _check_parent(target: Path, where: str) -> None:
    parent = target.absolute().parent
    if not parent.is_dir():
        missing = parent if not parent.exists() else f"{parent} (not a directory)"
        raise OutputPathError(f"{where}: the directory {missing} does not exist; "
                              "expected a file in an existing directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"{where}: the directory {parent} is not writable")


def _check_directory(target: Path, where: str) -> Path:
    if target.exists():
        if not target.is_dir():
            raise OutputPathError(f"{where}: exists and is not a directory; expected a directory")
        if not os.access(target, os.W_OK | os.X_OK):
            raise OutputPathError(f"{where}: the directory is not writable")
        return target
    ancestor = target.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputPathError(f"{where}: cannot create it: {ancestor} is not a writable directory")
    return target


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """A temporary file beside ``path`` with the same extension (libraries pick the
    format from it); renamed onto ``path`` when the block completes, removed when it
    raises (an exception or Ctrl-C)."""
    target = Path(os.fspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix,
                               dir=target.absolute().parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # the permissions a plain open() would give
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_bytes(path: PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: PathLike, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def save_figure(fig, path: PathLike, **savefig_kw) -> Path:
    """``fig.savefig`` into ``path`` atomically; the extension picks the format."""
    target = Path(os.fspath(path))
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format=target.suffix.lstrip(".").lower() or None, **savefig_kw)
    return target


def new_figure(**figure_kw):
    """A ``matplotlib.figure.Figure`` not registered with pyplot: drawing and saving it
    neither selects nor switches the process's backend, and a notebook shows it as the
    value of a cell."""
    from matplotlib.figure import Figure

    return Figure(**figure_kw)


def panels(ax, count: int, figsize: tuple, what: str, shape: tuple | None = None, **subplots_kw) -> tuple:
    """(Figure, list of ``count`` Axes) to draw ``what`` on: a new Figure of panels
    (stacked, or ``shape`` rows x columns) when ``ax`` is None, else the caller's Axes
    (one, or a sequence of ``count``, like python-control's ``ax=``) and their Figure."""
    if ax is None:
        subplots_kw.setdefault("sharex", True)
        fig = new_figure(figsize=figsize)
        rows, cols = shape or (count, 1)
        return fig, list(fig.subplots(rows, cols, squeeze=False, **subplots_kw).ravel())
    import numpy as np
    from matplotlib.axes import Axes

    axes = list(np.ravel(np.asarray(ax, dtype=object)))
    if len(axes) != count or not all(isinstance(a, Axes) for a in axes):
        from pzc.diagnostics import wrong_argument

        got = ", ".join(type(a).__name__ for a in axes)
        raise wrong_argument(f"ax= of {what}: expected {count} matplotlib Axes "
                             f"(one per panel), got {len(axes)} ({got})", repr(ax)[:80],
                             f"{count} matplotlib Axes, e.g. fig.subplots({count}, 1)")
    return axes[0].figure, axes


def finish_figure(fig, path: PathLike | None = None, own: bool = True, **savefig_kw):
    """``fig`` laid out (when pzc made it: ``own``) and saved atomically to ``path`` when
    one is given (:func:`save_figure`); returns the Figure."""
    if own:
        fig.tight_layout()
    if path is not None:
        save_figure(fig, path, **savefig_kw)
    return fig


def checked_option(path: PathLike, kind: str, option: str) -> Path:
    """:func:`check_output` for a command-line option: a bad path is a usage error."""
    from pzc.diagnostics import UsageError

    try:
        return check_output(path, kind, option)
    except OutputPathError as exc:
        raise UsageError(str(exc)) from None


def writes(**kinds: str):
    """Declare a command's output options (argument name -> kind of file). Every path
    given is checked before the command does any work, so a bad one is a usage error
    (exit 2), not a result lost after the solve; the writers then write atomically."""
    import functools

    def wrap(command):
        @functools.wraps(command)
        def checked(args) -> int:
            for name, kind in kinds.items():
                if getattr(args, name, None) is not None:
                    checked_option(getattr(args, name), kind, "--" + name.replace("_", "-"))
            return command(args)
        return checked
    return wrap

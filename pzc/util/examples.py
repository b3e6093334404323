"""The example specs and scripts that ship with pzc (package data: ``pzc/examples`` is the
repository's ``examples/``), for `pzc examples`: a one-line description of each, and a copy
into a directory of the user's, so that the tutorial (docs/tutorial.md) works from a wheel."""
from __future__ import annotations

import ast
import itertools
import re
import textwrap
from importlib import resources
from pathlib import Path

from pzc.diagnostics import UsageError

#: the files `pzc examples` lists (README.md is copied too, not listed)
LISTED = (".pzs", ".py")


def shipped() -> list:
    """The shipped files (``importlib.resources`` traversables), by name."""
    folder = resources.files("pzc") / "examples"
    if not folder.is_dir():  # a broken install: say so instead of listing nothing
        raise UsageError(f"the examples are missing from this installation of pzc ({folder})")
    return sorted((f for f in folder.iterdir() if f.is_file() and not f.name.startswith(".")),
                  key=lambda f: f.name)


def description(name: str, text: str, width: int = 90) -> str:
    """The first sentence of a script's docstring or of a spec's opening comment, shortened
    to ``width`` characters."""
    if name.endswith(".py"):
        opening = (ast.get_docstring(ast.parse(text)) or "").split("\n\n")[0]
    else:
        comments = itertools.takewhile(lambda line: line.startswith("#"), text.splitlines())
        opening = " ".join(itertools.takewhile(bool, (line.lstrip("#").strip() for line in comments)))
    sentence = re.split(r"(?<=[.;])\s", " ".join(opening.split()), maxsplit=1)[0]
    return textwrap.shorten(sentence, width, placeholder=" ...")


def listing() -> list[tuple[str, str]]:
    """(file name, one-line description) of each listed example."""
    return [(f.name, description(f.name, f.read_text(encoding="utf-8")))
            for f in shipped() if f.name.endswith(LISTED)]


def copy_to(directory: str | Path, force: bool = False) -> list[Path]:
    """Copy every shipped file into ``directory`` (created if missing). Refuses, copying
    nothing, when a file there would be overwritten, unless ``force``."""
    target = Path(directory)
    if target.exists() and not target.is_dir():
        raise UsageError(f"--copy {directory}: not a directory")
    files = shipped()
    clashes = [f.name for f in files if (target / f.name).exists()]
    if clashes and not force:
        shown = ", ".join(clashes[:3]) + (f" and {len(clashes) - 3} more" if len(clashes) > 3 else "")
        raise UsageError(f"--copy {directory}: would overwrite {shown}; add --force to replace them")
    try:
        target.mkdir(parents=True, exist_ok=True)
        written = []
        for f in files:
            (target / f.name).write_bytes(f.read_bytes())
            written.append(target / f.name)
    except OSError as exc:
        raise UsageError(f"--copy {directory}: {exc.strerror or exc}") from None
    return written


def examples_text(copy: str | None = None, force: bool = False) -> str:
    """What `pzc examples [--copy DIR [--force]]` prints: the listing, or what was copied."""
    if copy is not None:
        written = copy_to(copy, force)
        return f"copied {len(written)} files to {copy}; try: pzc compile {Path(copy) / 'brief.pzs'}"
    rows = listing()
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {text}" for name, text in rows)

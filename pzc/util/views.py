"""Notebook views of results, shared by every result class: the optional pandas import
(``to_pandas()``) and the compact HTML table of ``_repr_html_``."""
from __future__ import annotations

import html
from typing import Optional, Sequence

#: how to get pandas, named in the error when it is missing (pyproject's ``pandas`` extra)
PANDAS_HINT = "pip install 'pzc[pandas]' (or pip install pandas)"


def pandas():
    """The pandas module, or an ImportError that says how to install it."""
    try:
        import pandas
    except ImportError:
        raise ImportError(f"to_pandas() needs pandas, which is not installed: {PANDAS_HINT}") from None
    return pandas


def html_table(caption: str, body: Sequence[Sequence[object]], head: Optional[Sequence[str]] = None) -> str:
    """A compact HTML table (every cell escaped): ``caption`` above, ``head`` as the
    header row when given, then the ``body`` rows."""
    def row(cells, tag):
        return "<tr>" + "".join(f"<{tag}>{html.escape(str(c))}</{tag}>"
                                for c in cells) + "</tr>"

    lines = [f"<table><caption><b>{html.escape(caption)}</b></caption>"]
    if head:
        lines.append(row(head, "th"))
    lines += [row(cells, "td") for cells in body]
    lines.append("</table>")
    return "\n".join(lines)


def mark(inside: Optional[bool]) -> str:
    """A table cell for "inside its box": yes / NO / - (not known)."""
    return "-" if inside is None else ("yes" if inside else "NO")

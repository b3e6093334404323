"""The keywords of .pzs, read from the grammar itself so no highlighter can drift from it."""
from __future__ import annotations

import re
from functools import lru_cache

#: a .pzs name (the grammar's NAME terminal)
NAME = r"[A-Za-z_\u00b5\u03bc\u03a9][A-Za-z0-9_\u00b5\u03bc\u03a9]*"
#: a .pzs number (the grammar's NUMBER terminal)
NUMBER = r"(?:\d+(?:\.(?!\.)\d*)?|\.\d+)(?:[eE][+-]?\d+)?"


@lru_cache(maxsize=1)
def grammar_keywords() -> tuple[str, ...]:
    """Every word the grammar spells literally (``actuator``, ``inertia``, ``A`` ...), sorted."""
    from lark import Lark
    from lark.lexer import PatternStr

    from pzc.grammar.parser import GRAMMAR_PATH

    grammar = Lark(GRAMMAR_PATH.read_text(encoding="utf-8"), parser="lalr")
    words = {t.pattern.value for t in grammar.terminals
             if isinstance(t.pattern, PatternStr) and re.fullmatch(r"[A-Za-z]+", t.pattern.value)}
    return tuple(sorted(words))


#: keywords that are also units after a number (``2 A``), highlighted as units there
UNIT_KEYWORDS = ("A",)

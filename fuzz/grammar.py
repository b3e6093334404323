"""Specs drawn from the pzs grammar itself (pzc/grammar/pzs.lark) with Hypothesis.

``hypothesis.extra.lark.from_lark`` walks the grammar's rules; its terminals are given
explicitly here so the text lexes back as drawn: every keyword and punctuation mark is
followed by a space, names come from the examples (so references often resolve and the
semantic checks, not only the parser, get exercised) and numbers include the extreme
values of :data:`fuzz.mutate.EXTREME_NUMBERS`.
"""
from __future__ import annotations

import re
from functools import lru_cache

from hypothesis import strategies as st

from fuzz.mutate import EXTREME_NUMBERS, examples

NAME_RE = re.compile(r"[A-Za-z_\u00b5\u03bc\u03a9][A-Za-z0-9_\u00b5\u03bc\u03a9]*")
NUMBER_RE = re.compile(r"^(\d+(\.(?!\.)\d*)?|\.\d+)([eE][+-]?\d+)?$")
PLAIN_NUMBERS = ("1", "2", "20", "0.1", "0.3", "1e-9", "3.2e-6", "64151", "14", "40350", "5")


@lru_cache(maxsize=1)
def _names() -> tuple[str, ...]:
    words = {w for _, text in examples() for w in NAME_RE.findall(re.sub(r"#[^\n]*", "", text))}
    return tuple(sorted(words))


def pzs_specs() -> st.SearchStrategy[str]:
    """Whole .pzs files, syntactically valid by construction."""
    from hypothesis.extra.lark import from_lark
    from lark import Lark

    from pzc.grammar.parser import GRAMMAR_PATH

    grammar = Lark(GRAMMAR_PATH.read_text(encoding="utf-8"), parser="lalr")  # not the cached one:
    # from_lark reads the rules, which a parser restored from lark's cache does not keep
    numbers = tuple(n for n in EXTREME_NUMBERS if NUMBER_RE.match(n)) + PLAIN_NUMBERS
    explicit = {t.name: st.just(t.pattern.value + " ") for t in grammar.terminals
                if t.pattern.type == "str"}
    explicit["NAME"] = st.sampled_from(_names()).map(lambda w: w + " ")
    explicit["NUMBER"] = st.sampled_from(numbers).map(lambda n: n + " ")
    explicit["WS"] = st.just("\n")
    explicit["COMMENT"] = st.just("# c\n")
    return from_lark(grammar, start="start", explicit=explicit)


def grammar_texts(seed: int, count: int) -> list[str]:
    """``count`` grammar-drawn specs, the same for the same seed (no example database)."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import seed as hypothesis_seed

    drawn: list[str] = []

    @hypothesis_seed(seed)
    @settings(max_examples=count, database=None, deadline=None, phases=("generate",),
              suppress_health_check=list(HealthCheck))
    @given(pzs_specs())
    def collect(text):
        drawn.append(text)

    collect()
    return drawn[:count]

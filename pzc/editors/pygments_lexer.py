"""A Pygments lexer for .pzs (registered as ``pzs`` by entry point: ``pygmentize -l pzs``)."""
from __future__ import annotations

from pygments.lexer import RegexLexer, bygroups, default, words
from pygments.token import Comment, Keyword, Name, Number, Operator, Punctuation, Whitespace

from pzc.editors.keywords import NAME, NUMBER, UNIT_KEYWORDS, grammar_keywords

_BLOCKS = ("actuator", "circuit", "task", "power", "gait")
_NOT_UNIT = "|".join(k for k in grammar_keywords() if k not in UNIT_KEYWORDS)


class PzsLexer(RegexLexer):
    """Blocks and their names, keywords, numbers with their units, operators, comments.

    A word after a number on the same line is its unit (``1 nF``, ``3.2e-6 N*m/rad``)
    unless it is a keyword (``steps 20 start ...``)."""

    name = "pzs"
    aliases = ["pzs"]
    filenames = ["*.pzs"]
    mimetypes = ["text/x-pzs"]

    tokens = {
        "root": [
            (r"[ \t\r\n]+", Whitespace),
            (r"#[^\n]*", Comment.Single),
            (rf"({'|'.join(_BLOCKS)})(\s+)({NAME})(\s*)(\{{)",
             bygroups(Keyword.Declaration, Whitespace, Name.Class, Whitespace, Punctuation)),
            (rf"({NUMBER})([ \t]+)(?!(?:{_NOT_UNIT})\b)({NAME}(?:\^-?{NUMBER})?)",
             bygroups(Number.Float, Whitespace, Name.Builtin), "unit"),
            (NUMBER, Number.Float),
            (words(grammar_keywords(), suffix=r"\b"), Keyword),
            (NAME, Name),
            (r"->|\+-|±|\.\.|[-+*/^=%]", Operator),
            (r"[{}\[\](),;]", Punctuation),
        ],
        # the rest of a compound unit: N*m/rad, kg*m^2, V/s^2
        "unit": [
            (rf"([*/])({NAME})(\^-?{NUMBER})?", bygroups(Operator, Name.Builtin, Name.Builtin)),
            default("#pop"),
        ],
    }

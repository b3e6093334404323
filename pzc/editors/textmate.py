"""The TextMate grammar of .pzs (VS Code and other TextMate editors), generated from the
grammar's keywords: ``python -m pzc.editors.textmate > editors/vscode/syntaxes/pzs.tmLanguage.json``
(tests/test_editors.py checks the file is what this prints)."""
from __future__ import annotations

import json

from pzc.editors.keywords import NAME, NUMBER, UNIT_KEYWORDS, grammar_keywords

_BLOCKS = ("actuator", "circuit", "task", "power", "gait")


def keyword_pattern(keywords) -> str:
    """The one regex of the keyword rule; tests read the keyword list back from it."""
    return r"\b(?:" + "|".join(keywords) + r")\b"


def tm_grammar() -> dict:
    not_unit = "|".join(k for k in grammar_keywords() if k not in UNIT_KEYWORDS)
    unit = rf"{NAME}(?:\^-?{NUMBER})?(?:[*/]{NAME}(?:\^-?{NUMBER})?)*"
    return {
        "$schema": "https://raw.githubusercontent.com/martinring/tmlanguage/master/tmlanguage.json",
        "name": "pzs",
        "scopeName": "source.pzs",
        "fileTypes": ["pzs"],
        "patterns": [{"include": f"#{rule}"} for rule in
                     ("comment", "block", "quantity", "number", "keyword", "operator", "name")],
        "repository": {
            "comment": {"name": "comment.line.number-sign.pzs", "match": "#.*$"},
            "block": {
                "match": rf"\b({'|'.join(_BLOCKS)})\s+({NAME})\s*(?=\{{)",
                "captures": {"1": {"name": "storage.type.pzs"},
                             "2": {"name": "entity.name.type.pzs"}}},
            "quantity": {
                "match": rf"({NUMBER})[ \t]+(?!(?:{not_unit})\b)({unit})",
                "captures": {"1": {"name": "constant.numeric.pzs"},
                             "2": {"name": "support.constant.unit.pzs"}}},
            "number": {"name": "constant.numeric.pzs", "match": NUMBER},
            "keyword": {"name": "keyword.other.pzs", "match": keyword_pattern(grammar_keywords())},
            "operator": {"name": "keyword.operator.pzs", "match": r"->|\+-|±|\.\.|[-+*/^=%]"},
            "name": {"name": "variable.other.pzs", "match": NAME},
        },
    }


def tm_grammar_text() -> str:
    return json.dumps(tm_grammar(), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    print(tm_grammar_text(), end="")

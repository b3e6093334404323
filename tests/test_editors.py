"""Editor support that is not the language server: the grammar's keywords, the Pygments
lexer (entry point) and the TextMate grammar of editors/vscode (docs/editors.md)."""
from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

from pzc.editors.keywords import grammar_keywords
from pzc.editors.textmate import tm_grammar_text

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.pzs"))
VSCODE = ROOT / "editors" / "vscode"


def test_the_keywords_are_the_words_the_grammar_spells():
    words = grammar_keywords()
    assert {"actuator", "circuit", "task", "power", "gait", "inertia", "minimize", "A", "B"} <= set(words)
    assert not {"s", "theta", "V"} & set(words)  # names and units are not keywords
    lark_text = (ROOT / "pzc" / "grammar" / "pzs.lark").read_text()
    assert all(f'"{w}"' in lark_text for w in words)


def test_the_textmate_grammar_is_valid_json_and_generated_from_the_grammar():
    text = (VSCODE / "syntaxes" / "pzs.tmLanguage.json").read_text(encoding="utf-8")
    grammar = json.loads(text)
    assert text == tm_grammar_text(), "regenerate: python -m pzc.editors.textmate > editors/vscode/syntaxes/pzs.tmLanguage.json"
    keyword_rule = grammar["repository"]["keyword"]["match"]
    listed = re.fullmatch(r"\\b\(\?:(.*)\)\\b", keyword_rule).group(1).split("|")
    assert sorted(listed) == list(grammar_keywords())
    for rule in grammar["repository"].values():
        re.compile(rule["match"])  # the patterns use only syntax Python and Oniguruma share


def test_the_vscode_extension_declares_the_language_and_its_grammar():
    package = json.loads((VSCODE / "package.json").read_text())
    [language] = package["contributes"]["languages"]
    [grammar] = package["contributes"]["grammars"]
    assert language["extensions"] == [".pzs"] and grammar["language"] == language["id"] == "pzs"
    assert (VSCODE / grammar["path"]).is_file() and (VSCODE / language["configuration"]).is_file()
    config = json.loads((VSCODE / language["configuration"]).read_text())
    assert config["comments"]["lineComment"] == "#"


needs_pygments = pytest.mark.skipif(importlib.util.find_spec("pygments") is None,
                                    reason="the lexer needs Pygments (pip install 'pzc[pygments]')")


def lex(text: str):
    from pygments.lexers import get_lexer_by_name

    return list(get_lexer_by_name("pzs").get_tokens(text))


@needs_pygments
@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_every_example_lexes_without_an_error_token(path):
    from pygments.token import Error

    tokens = lex(path.read_text(encoding="utf-8"))
    assert [t for t in tokens if t[0] in Error] == []
    assert "".join(text for _, text in tokens).rstrip("\n") == path.read_text(encoding="utf-8").rstrip("\n")


@needs_pygments
def test_the_lexer_is_found_by_entry_point_and_file_name():
    from pygments.lexers import get_lexer_for_filename

    assert get_lexer_for_filename("x.pzs").name == "pzs"


@needs_pygments
def test_the_lexer_tells_blocks_keywords_numbers_units_and_comments_apart():
    from pygments.token import Comment, Keyword, Name, Number

    kinds = {text: kind for kind, text in lex("actuator leg {\n  stiffness 3.2e-6 N*m/rad  # k\n"
                                                "  gain 2 A\n}\ntask t { steps 20 start x 0 rad }\n")
             if text.strip()}
    assert kinds["actuator"] in Keyword and kinds["leg"] is Name.Class
    assert kinds["stiffness"] in Keyword and kinds["steps"] in Keyword and kinds["start"] in Keyword
    assert kinds["3.2e-6"] in Number and kinds["20"] in Number
    assert kinds["N"] is kinds["m"] is kinds["rad"] is kinds["A"] is Name.Builtin  # A after a number: ampere
    assert kinds["# k"] in Comment and kinds["x"] is Name

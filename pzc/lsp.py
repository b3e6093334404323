"""The .pzs language server (``pzc-lsp``, optional extra ``[lsp]``; docs/editors.md).

One process serves an editor session over stdio: the parse and analyse stages stay
loaded, so the diagnostics of an edit cost one :func:`pzc.semantic.load.loads` (the
`pzc check` of the text) and nothing else. It publishes those diagnostics with their
ranges, hovers a quantity with its SI value and dimension, completes keywords and the
names of the document, and goes to the block that declares a name (an actuator, a
circuit, a task, a power block).

The answers are plain functions of the text (``diagnostics_of``, ``hover_text``,
``definition_span``, ``completion_words``); :func:`build_server` wires them to pygls.
Positions: a :class:`~pzc.diagnostics.Span` is 1-based with an exclusive end, an LSP
position 0-based; .pzs names and numbers are in the Basic Multilingual Plane, where a
character is one UTF-16 unit, so columns map one to one.
"""
from __future__ import annotations

import argparse
import dataclasses
from typing import Iterator, Optional

from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError, Span
from pzc.grammar import ast

SERVER_NAME = "pzc-lsp"


def diagnostics_of(source: str, file: str) -> list[Diagnostic]:
    """What `pzc check` reports for ``source``: every diagnostic, none when it checks."""
    from pzc.semantic.load import loads

    try:
        loads(source, file)
    except PzcError as err:
        return err.diagnostics
    return []


def parse_tree(source: str, file: str) -> Optional[ast.Spec]:
    """The syntax tree of ``source``, or None when it does not parse."""
    from pzc.grammar.parser import parse

    try:
        return parse(source, file)
    except PzcError:
        return None


def nodes(value) -> Iterator:
    """Every AST node under ``value`` (itself included), depth first."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, (tuple, list)):
            stack.extend(reversed(item))
        elif dataclasses.is_dataclass(item) and not isinstance(item, (Span, type)):
            yield item
            stack.extend(reversed([getattr(item, f.name) for f in dataclasses.fields(item)]))


def contains(span: Span, line: int, column: int) -> bool:
    """Whether the 1-based ``line``:``column`` is inside ``span`` (end exclusive)."""
    return span.line > 0 and (span.line, span.column) <= (line, column) < (span.end_line, span.end_column)


def node_at(tree: ast.Spec, kind: type, line: int, column: int):
    """The innermost node of ``kind`` whose span holds the position, or None."""
    found = None
    for node in nodes(tree.blocks):
        if isinstance(node, kind) and contains(node.span, line, column):
            found = node  # depth first: a later match is nested in an earlier one
    return found


def quantity_hover(quantity: ast.Quantity) -> str:
    """``1 nF``: its value in SI units and its dimension (pint, pzc.semantic.units)."""
    from pzc.semantic.units import resolve, si_factor, si_text, unit_text

    written = f"{quantity.value.text or quantity.value.value} {unit_text(quantity.unit)}"
    try:
        unit = resolve(quantity.unit)
    except PzcError as err:
        return f"**{written}**: {err.first.message}"
    si = quantity.value.value * si_factor(unit)
    dims = str(unit.dimensionality)
    dimension = "dimensionless" if dims == "dimensionless" else dims
    return f"**{written}** = {si:.6g} {si_text(unit)}\n\ndimension: {dimension}"


def declared_blocks(tree: ast.Spec) -> dict[str, ast.Block]:
    """Block name -> its block (the first, when a name is declared twice)."""
    blocks: dict[str, ast.Block] = {}
    for block in tree.blocks:
        blocks.setdefault(block.name.text, block)
    return blocks


def hover_text(tree: ast.Spec, line: int, column: int) -> Optional[str]:
    """The hover at a 1-based position: a quantity, or a name that names a block."""
    quantity = node_at(tree, ast.Quantity, line, column)
    if quantity is not None:
        return quantity_hover(quantity)
    name = node_at(tree, ast.Name, line, column)
    block = declared_blocks(tree).get(name.text) if name is not None else None
    if block is not None:
        return f"{block.kind} **{block.name.text}** (line {block.name.span.line}, {len(block.fields)} fields)"
    return None


def definition_span(tree: ast.Spec, line: int, column: int) -> Optional[Span]:
    """Where the block named at a 1-based position is declared (its name), or None."""
    name = node_at(tree, ast.Name, line, column)
    block = declared_blocks(tree).get(name.text) if name is not None else None
    return block.name.span if block is not None else None


def completion_words(tree: Optional[ast.Spec]) -> list[tuple[str, str]]:
    """(word, kind) pairs to complete: the grammar's keywords ("keyword"), the declared
    blocks ("block") and the other names of the document ("name")."""
    from pzc.editors.keywords import grammar_keywords

    words = {k: "keyword" for k in grammar_keywords()}
    if tree is not None:
        for node in nodes(tree.blocks):
            if isinstance(node, ast.Name):
                words.setdefault(node.text, "name")
        words.update({name: "block" for name in declared_blocks(tree)})
    return sorted(words.items())


# ---- the protocol (pygls) ---------------------------------------------------------


def lsp_range(span: Span):
    """A Span as an LSP Range; a diagnostic without a position sits at the file's start."""
    from lsprotocol import types

    if span.line <= 0:
        return types.Range(types.Position(0, 0), types.Position(0, 0))
    return types.Range(types.Position(span.line - 1, span.column - 1),
                       types.Position(span.end_line - 1, span.end_column - 1))


def lsp_diagnostic(diag: Diagnostic):
    from lsprotocol import types

    notes = [f"expected: {diag.expected}" if diag.expected else "", f"help: {diag.help}" if diag.help else ""]
    severity = types.DiagnosticSeverity.Warning if diag.severity == "warning" else types.DiagnosticSeverity.Error
    return types.Diagnostic(range=lsp_range(diag.span), message="\n".join([diag.message, *filter(None, notes)]),
                            severity=severity, code=diag.code.value, source="pzc")


class Documents:
    """The syntax tree of each open document, from its last text that parsed, so hover,
    completion and definition keep working while an edit is half typed. Trees are built
    on demand (a hover, a completion), not on every edit."""

    def __init__(self):
        self._parsed: dict[str, str] = {}  # uri -> the last text without a syntax error
        self._trees: dict[str, tuple[str, Optional[ast.Spec]]] = {}

    def checked(self, uri: str, source: str, found: list[Diagnostic]) -> None:
        """Note the diagnostics of ``source``: it parses unless one of them is E-syntax."""
        if not any(d.code is Code.SYNTAX for d in found):
            self._parsed[uri] = source

    def tree(self, uri: str, source: str, file: str) -> Optional[ast.Spec]:
        cached = self._trees.get(uri)
        if cached is not None and cached[0] == source:
            return cached[1]
        tree = parse_tree(source, file)
        if tree is None and uri in self._parsed:
            tree = parse_tree(self._parsed[uri], file)
        self._trees[uri] = (source, tree)
        return tree

    def forget(self, uri: str) -> None:
        self._parsed.pop(uri, None)
        self._trees.pop(uri, None)


def build_server():
    """The pygls server with pzc's features registered."""
    from importlib.metadata import version

    from lsprotocol import types
    from pygls.lsp.server import LanguageServer
    from pygls.uris import to_fs_path

    server = LanguageServer(SERVER_NAME, version("pzc"), text_document_sync_kind=types.TextDocumentSyncKind.Full)
    documents = Documents()

    def text_of(uri: str) -> tuple[str, str]:
        return server.workspace.get_text_document(uri).source, to_fs_path(uri) or uri

    def publish(uri: str) -> None:
        source, file = text_of(uri)
        found = diagnostics_of(source, file)
        documents.checked(uri, source, found)
        server.text_document_publish_diagnostics(types.PublishDiagnosticsParams(
            uri=uri, diagnostics=[lsp_diagnostic(d) for d in found]))

    def tree_at(uri: str):
        source, file = text_of(uri)
        return documents.tree(uri, source, file)

    @server.feature(types.TEXT_DOCUMENT_DID_OPEN)
    def did_open(ls, params: types.DidOpenTextDocumentParams):
        publish(params.text_document.uri)

    @server.feature(types.TEXT_DOCUMENT_DID_CHANGE)
    def did_change(ls, params: types.DidChangeTextDocumentParams):
        publish(params.text_document.uri)

    @server.feature(types.TEXT_DOCUMENT_DID_SAVE)
    def did_save(ls, params: types.DidSaveTextDocumentParams):
        publish(params.text_document.uri)

    @server.feature(types.TEXT_DOCUMENT_DID_CLOSE)
    def did_close(ls, params: types.DidCloseTextDocumentParams):
        documents.forget(params.text_document.uri)
        server.text_document_publish_diagnostics(
            types.PublishDiagnosticsParams(uri=params.text_document.uri, diagnostics=[]))

    @server.feature(types.TEXT_DOCUMENT_HOVER)
    def hover(ls, params: types.HoverParams):
        tree = tree_at(params.text_document.uri)
        pos = params.position
        text = hover_text(tree, pos.line + 1, pos.character + 1) if tree is not None else None
        if text is None:
            return None
        return types.Hover(contents=types.MarkupContent(kind=types.MarkupKind.Markdown, value=text))

    @server.feature(types.TEXT_DOCUMENT_DEFINITION)
    def definition(ls, params: types.DefinitionParams):
        tree = tree_at(params.text_document.uri)
        pos = params.position
        span = definition_span(tree, pos.line + 1, pos.character + 1) if tree is not None else None
        if span is None:
            return None
        return types.Location(uri=params.text_document.uri, range=lsp_range(span))

    kinds = {"keyword": types.CompletionItemKind.Keyword, "block": types.CompletionItemKind.Class,
             "name": types.CompletionItemKind.Variable}

    @server.feature(types.TEXT_DOCUMENT_COMPLETION)
    def completion(ls, params: types.CompletionParams):
        words = completion_words(tree_at(params.text_document.uri))
        return types.CompletionList(is_incomplete=False, items=[
            types.CompletionItem(label=word, kind=kinds[kind], detail=kind) for word, kind in words])

    return server


def main(argv: Optional[list[str]] = None) -> int:
    """``pzc-lsp [--stdio]``: serve one editor over standard input and output."""
    parser = argparse.ArgumentParser(prog=SERVER_NAME, description="the .pzs language server (docs/editors.md)")
    parser.add_argument("--stdio", action="store_true", help="talk LSP over stdin/stdout (the default and only transport)")
    parser.parse_args(argv)
    try:
        server = build_server()
    except ImportError as err:
        parser.exit(2, f"{SERVER_NAME}: error: {err.name} is not installed; pip install 'pzc[lsp]'\n")
    import pzc.semantic.load  # noqa: F401  the stages every edit runs, loaded once, before the first edit
    import pzc.semantic.units  # noqa: F401  (the pint registry)

    server.start_io()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Editor support for .pzs files: the keyword list read from the grammar, a Pygments lexer
(entry point ``pygments.lexers``) and the generator of the TextMate grammar under
``editors/vscode`` (docs/editors.md). The language server is :mod:`pzc.lsp`."""

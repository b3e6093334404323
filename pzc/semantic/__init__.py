"""Semantic stage: the checked model of a spec (names resolved, units converted, every
rule of the language enforced at its span). ``analyser.analyse(source, file)`` is the
entry point; ``model`` holds the dataclasses it returns."""

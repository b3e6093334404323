"""The Python builder: actuators, circuits, tasks, power and gait blocks as Python
objects, checked by the same analyser as a ``.pzs`` file (docs/python.md).

Each keyword argument is one field of the text language (docs/language.md), its value
written as the field's text (``"1 nF"``), a number, a pint quantity, or, for the fields a
block repeats (``level``, ``edge``, ``node``, ``mode``, ``final`` ...), a dict or list of
them. The builder renders every field to its ``.pzs`` line, parses it with the one
grammar (so every form the language has is accepted, ranges and transfer functions
included) and gives every node of the syntax tree the position of the Python argument
that wrote it; then the unchanged analyser runs on the tree. One semantic stage, one set
of diagnostics: a wrong unit is the same ``E-unit`` error as in a file, at
``script.py:LINE:COLUMN`` of the keyword argument (or at ``<actuator NAME>`` when the
call has no source file, e.g. ``python -c``).
"""
from __future__ import annotations

from pzc.builder.blocks import Actuator, Block, Circuit, Gait, Power, Task, spec

__all__ = ["Actuator", "Block", "Circuit", "Gait", "Power", "Task", "spec"]

"""Lowering stage: the pass chain that turns a switched task into the IR, each pass a
reduction whose result can be inverted back to a mode sequence."""

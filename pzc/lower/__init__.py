"""Lowering stage: the one pass chain that turns a switched task into the IR, each pass
a reduction whose result can be inverted back to a mode sequence
(:func:`lower`, :func:`default_chain`, :class:`LoweringOptions`)."""
from pzc.lower.driver import NotLinearisable, default_chain, lower
from pzc.lower.options import LoweringOptions

__all__ = ["LoweringOptions", "NotLinearisable", "default_chain", "lower"]

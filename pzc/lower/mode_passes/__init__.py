"""Reformulation passes for mode automata with a continuous circuit state (thesis Case 2,
eqs 3.16-3.21), one module per pass, in the style of :mod:`pzc.lower.passes`.

Each pass is a reduction (:mod:`pzc.lower.chain`) with a ``name``, a docstring with
*Accepts*, *Produces*, *Requires* and *Inverse*, ``accepts``,
``apply(lowered) -> (lowered, inverse data)`` and ``invert``, on a
:class:`pzc.lower.chain.Lowered` whose ``task`` is a
:class:`pzc.task.switched.ModeTask`. The chain is assembled in
:func:`pzc.lower.modes.mode_pass_chain`; the facts the passes hand each other are the
typed fields of :class:`pzc.lower.layout.Layout` (indicators, transitions, edges,
edge_block, bounds, circuit_state, state_box, products, product_box, formulation,
charge_rows, objective_unit, unscaled), each documented there with the pass that sets it.
"""

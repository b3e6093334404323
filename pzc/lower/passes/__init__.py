"""The reformulation passes of the one chain (:func:`pzc.lower.driver.default_chain`), one
module per pass (or pass pair), each a reduction (:mod:`pzc.lower.chain`) whose
docstring states what it Accepts, Produces, Requires and how it is inverted (Inverse).
The passes written once for both kinds of switched task derive from
:class:`pzc.lower.chain.BothKinds`; the others run on one kind only, chosen by
``task.is_finite_state``."""

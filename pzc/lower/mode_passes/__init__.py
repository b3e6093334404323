"""Reformulation passes for mode automata with a continuous circuit state (thesis Case 2,
eqs 3.16-3.21), one module per pass, in the style of :mod:`pzc.lower.passes`.

Each pass has a ``name``, a docstring with *Accepts*, *Produces* and *Requires*, and
``apply(lowered) -> lowered`` returning a new :class:`pzc.lower.passes.base.Lowered`
whose ``task`` is a :class:`pzc.task.switched.ModeTask`. The chain is assembled in
:func:`pzc.lower.modes.mode_pass_chain`.

layout keys (set by the pass named in brackets):
  "bounds"        ModeBounds used for every M and variable bound   [lower_modes]
  "options"       the ModeLoweringOptions of the chain              [lower_modes]
  "modes"         Block of binaries w[k, m], k = 0..N-1             [mode-indicators]
  "transitions"   "pairwise" or "edgeflow"                          [transitions]
  "edges"         list of (a, b) mode index pairs (edge flow)       [mode-edge-flow]
  "edge_block"    Block of flows f[k, j] (edge flow)                [mode-edge-flow]
  "state"         Block of c[k, i], k = 0..N-1                      [circuit-state]
  "state_box"     (lo, hi) arrays (N, n) given to c                 [circuit-state]
  "products"      Block of p[k, m, i] = w[k+1, m]·c_i(k), k = 0..N-2 [products-*]
  "product_box"   (lo, hi) arrays (N-1, M, n) used as m and M       [products-*]
  "formulation"   "hull", "bigm" or "naive"                         [products-*]
  "charge_rows"   how closings are counted                          [mode-charge-limit]
  "objective_unit" "J", "V" or "switches"                           [objective passes]
  "unscaled"      the IR before scaling                             [scaling]
"""

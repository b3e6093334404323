"""One set of formulation choices for every switched task.

The options that only one kind of task uses are ignored by the other: ``dynamics`` only
matters on finite-state tasks (the plant over the horizon on u(k) = Σ V_l z[k, l]),
``products`` only on circuits with a continuous state (the products w·c(k-1), eq 3.19).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

TRANSITIONS = ("pairwise", "edgeflow")
DYNAMICS = ("condensed", "sparse")
PRODUCTS = ("hull", "bigm", "naive")

#: the measured default for both kinds (docs/performance.md)
DEFAULT_TRANSITIONS = "pairwise"


@dataclass(frozen=True)
class LoweringOptions:
    """Formulation choices; the defaults were picked by measurement (docs/performance.md).

    transitions: "pairwise" (the thesis's w[k-1,a] + w[k,b] <= 1) or "edgeflow"
                 (time-expanded path, binary flows); None: the measured default,
                 pairwise for both kinds. On the thesis 5.2 study pairwise exclusion and
                 condensed dynamics solved fastest (same LP bound as edge flow on
                 two-level circuits, ``benchmarks/formulations.py``); on the section
                 3.3.4 automaton the LP bound depends on the products, not on the
                 transitions, and pairwise + hull was the only combination to prove
                 both N = 20 optima within 60 s (``benchmarks/mode_formulations.py``).
    dynamics:    finite-state tasks: "condensed" (eq 2.7, no state variables) or
                 "sparse" (eq 2.3, plant states as variables).
    scale:       run the scaling pass (rows and objective nondimensionalised).
    products:    circuits: "hull" (disaggregated), "bigm" (eq 3.19 with M, m from
                 reachability) or "naive" (eq 3.19 with M = Vmax, m = Vmin as in the
                 thesis).
    """

    transitions: Optional[str] = None
    dynamics: str = "condensed"
    scale: bool = True
    products: str = "hull"

    def resolved(self, modes: Optional[bool] = None) -> "LoweringOptions":
        """These options with the measured default filled in (the same for both kinds;
        ``modes`` is accepted for the callers that still name the kind)."""
        return replace(self, transitions=self.transitions or DEFAULT_TRANSITIONS)

    def validate(self) -> "LoweringOptions":
        """The resolved options, or ValueError naming the choices of the unknown one."""
        o = self.resolved()
        for field, value, choices in (("transitions", o.transitions, TRANSITIONS),
                                      ("dynamics", o.dynamics, DYNAMICS),
                                      ("products", o.products, PRODUCTS)):
            if value not in choices:
                raise ValueError(f"unknown formulation {field}={value!r}; expected one of "
                                 f"{', '.join(choices)}")
        return o

"""Robust switching sequences (thesis 2.5.1, Fig 2.8), for either kind of circuit.

``family`` (the uncertain systems of a task), ``solve`` (the integer problem with the
worst-case systems as scenario loads, and the tolerance diagnosis), ``loop`` (the
algorithm of Fig 2.8 and the Monte-Carlo check), ``report`` (summary, text, plot).
"""
from pzc.analysis.robust.loop import (MonteCarlo, RobustOutcome, Round, ToleranceBracket,
                                      monte_carlo, replace_tolerances, run_robust, worst_cases)

__all__ = ["MonteCarlo", "RobustOutcome", "Round", "ToleranceBracket", "monte_carlo",
           "replace_tolerances", "run_robust", "worst_cases"]

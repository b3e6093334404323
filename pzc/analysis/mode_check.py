"""Bridge to :mod:`pzc.check` for the callers of the former mode-circuit check (the API's
mode path and the Case-2 OSQP heuristic); goes when they call pzc.check."""
from pzc.check import check as check_modes, next_step_power, signal_label  # noqa: F401  # bridge: goes with the twin callers

"""Fast exact integer re-solves for the sensor-scheduling Monte Carlo (thesis chapter IV).

At an update time T_u many small integer problems (eq 4.7: choose binary u(T_u .. N-1)
minimising the weighted final error) differ only in the estimate x̂(T_u). They are
solved exactly, for a whole batch of estimates at once:

- :class:`ErrorTable` (m <= 22): all 2^m sequences in a KD-tree, one query per sample;
- :class:`MeetInTheMiddle` (m <= 40): both halves enumerated, 2^m1 queries per sample;
- :func:`resolve` / :class:`Resolver`: picks one and returns which ran.

Only numpy and scipy are used (no MIQP solver: HiGHS has none).
"""
from .enumerate_kd import MAX_TABLE_M, ChargeLimitedTable, ErrorTable, TableTooLarge
from .meet_middle import MAX_MITM_M, HorizonTooLong, MeetInTheMiddle
from .problem import ReSolveProblem, charge_limit_mask, decode, rises
from .resolve import METHODS, Resolution, Resolver, resolve

__all__ = ["MAX_TABLE_M", "MAX_MITM_M", "METHODS", "ChargeLimitedTable", "ErrorTable",
           "HorizonTooLong", "MeetInTheMiddle", "ReSolveProblem", "Resolution", "Resolver",
           "TableTooLarge", "charge_limit_mask", "decode", "resolve", "rises"]

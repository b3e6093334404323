"""Bridge to :mod:`pzc.diagnose` for the API's mode path; goes when it calls pzc.diagnose."""
from pzc.diagnose import diagnose as diagnose_modes, reachable_ranges  # noqa: F401  # bridge: goes with api_modes

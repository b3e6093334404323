"""Bridge to :mod:`pzc.diagnose` for the API's level path; goes when it calls pzc.diagnose."""
from pzc.diagnose import diagnose as diagnose_infeasible, smallest_tolerance_factor  # noqa: F401  # bridge: goes with api.py

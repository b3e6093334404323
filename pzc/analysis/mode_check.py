"""Adapter for pzc/api.py's mode path (goes when it calls pzc.check.check)."""
from pzc.check import check as check_modes  # noqa: F401  # bridge: goes with pzc/api.py

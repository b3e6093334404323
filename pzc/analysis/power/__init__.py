"""Power system of thesis chapter V: storage capacitor, solar cell, micro-battery with
boost converter, available switching frequency and battery life.

Plain dataclasses and functions in SI units; plots live in :mod:`.plots` (matplotlib is
imported only there). See docs/power.md.
"""

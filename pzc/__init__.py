"""pzc: energy-optimal switching control of piezoelectric actuators."""

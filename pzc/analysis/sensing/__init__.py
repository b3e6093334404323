"""Sensor scheduling mathematics of thesis chapter IV (stochastic plant, intermittent
Kalman filter, reduced objective over measurement times). Plain numpy; the plots live
in :mod:`.plots` and import matplotlib only when used."""
from .cases import section_4_4
from .kalman import (ScheduleCovariances, estimate_distribution, estimate_update,
                     kalman_gain, measurement_update, predict, prior_covariance,
                     schedule_covariances)
from .model import StochasticPlant
from .reduced import (ScheduleScan, full_measurement_curve, reduced_covariance,
                      reduced_objective, scan, single_measurement_curve)

__all__ = ["StochasticPlant", "section_4_4", "ScheduleCovariances", "schedule_covariances",
           "kalman_gain", "measurement_update", "prior_covariance", "estimate_update",
           "predict", "estimate_distribution", "ScheduleScan", "scan", "reduced_objective",
           "reduced_covariance", "single_measurement_curve", "full_measurement_curve"]

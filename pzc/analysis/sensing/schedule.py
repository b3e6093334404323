"""The three-step strategy of thesis section 4.3 for a .pzs task with `sensor` lines.

Step 1: the open-loop sequence (the task's own objective: ``minimize error``, eq 4.17,
        or ``minimize energy``, section 4.5), solved and checked by the normal pipeline.
Step 2: the measurement times from the reduced objective (eqs 4.14-4.16 / A.4 / B.4),
        evaluated exactly for every combination; the last measurement must leave the
        update time T_u = T_last + delay at least n steps before the end (section 4.3:
        "measurements need to be taken at least n steps before the end"), which is the
        thesis's own shift from 18/24 to 17/23 in 4.4.2.3.
Step 3: the assumption check (eq 4.12) by Monte Carlo with exact integer updates: the
        estimated final error the update leaves must be small against the reduced
        objective. ``updates`` > 1 updates at the last ``updates`` measurement times.

Brute force (Fig 4.4): the same Monte Carlo for every (T_l, T_u) pair with one
measurement, on common random numbers; the count of integer problems of each method is
reported as in Table 4.1.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .model import StochasticPlant
from .onoff import OnOffMonteCarlo, draws, onoff_closed_loop, open_loop
from .reduced import ScheduleScan, scan

#: the assumption of eq 4.12 "holds" when the update's estimated final error is at most
#: this fraction of the reduced objective (the thesis: 2.3 against 405, i.e. 0.6 %)
ASSUMPTION_RATIO = 0.05


@dataclass(frozen=True)
class Schedule:
    plant: StochasticPlant
    nominal: np.ndarray  # step 1: the open-loop 0/1 sequence
    scan: ScheduleScan  # step 2
    times: tuple[int, ...]
    update_times: tuple[int, ...]
    expected: float  # the reduced objective at ``times`` (eq B.4)
    monte_carlo: OnOffMonteCarlo  # step 3
    open_loop_error: float  # the same samples without feedback
    samples: int
    seed: int
    level_task: Optional[object] = None  # step 1's level task (SwitchedTask): MILP re-solves beyond 40 steps

    def resolvers(self, workers: int = 1, scheduler: Optional[str] = None):
        """The re-solver factory of this schedule's updates (:func:`resolver_factory`)."""
        return resolver_factory(self.plant, self.level_task, workers, scheduler)

    @property
    def assumption_holds(self) -> bool:
        return self.monte_carlo.assumption_mean <= ASSUMPTION_RATIO * self.expected

    @property
    def integer_problems(self) -> int:
        """Step 1's problem plus the Monte Carlo's (Table 4.1, "reduced optimization")."""
        return 1 + self.monte_carlo.problems

    def brute_force_problems(self, pairs: int) -> int:
        """Table 4.1's brute-force count: one problem per sample and candidate pair."""
        return 1 + self.samples * pairs

    def to_pandas(self):
        """Step 2's scan as a DataFrame: one row per candidate schedule (the measurement
        times ``T_l1``.. in steps) with its reduced objective (eq B.4). Needs pandas."""
        from pzc.util.views import pandas

        times = np.asarray(self.scan.times)
        columns = {f"T_l{i + 1}": times[:, i] for i in range(times.shape[1])}
        return pandas().DataFrame({**columns, "objective": np.asarray(self.scan.objective)})

    def plot(self, ax=None, *, path: Optional[str] = None):
        """The reduced objective against the measurement time (Fig 4.3), or over both
        times for two measurements (Fig 4.5), as a matplotlib Figure (``pzc schedule
        --plot``); ``ax``: the caller's Axes; ``path``: also saved."""
        from .plots import plot_single_measurement, plot_two_measurements

        if len(self.times) > 2:
            from pzc.diagnostics import wrong_argument

            raise wrong_argument(f"Schedule.plot draws one or two measurement times; this schedule has "
                                 f"{len(self.times)}", str(self.times), "a schedule of one or two measurements",
                                 "to_pandas() holds the scan of every schedule")
        draw = plot_single_measurement if len(self.times) == 1 else plot_two_measurements
        return draw(self.plant, path, ax=ax)

    def __repr__(self) -> str:
        mc = self.monte_carlo
        return (f"<pzc Schedule: measure at {', '.join(map(str, self.times))}, update at "
                f"{', '.join(map(str, self.update_times)) or 'none'}; expected error {self.expected:.4g}, "
                f"Monte Carlo {mc.mean:.4g} (open loop {self.open_loop_error:.4g}), assumption "
                f"{'holds' if self.assumption_holds else 'does NOT hold'}>")

    def _repr_html_(self) -> str:
        from pzc.util.views import html_table

        mc = self.monte_carlo
        rows = [["measurement times (steps)", ", ".join(map(str, self.times))],
                ["update times (steps)", ", ".join(map(str, self.update_times)) or "none"],
                ["expected error (eq B.4)", f"{self.expected:.4g}"],
                ["Monte Carlo error", f"{mc.mean:.4g} ± {mc.standard_error:.2g} ({self.samples} samples, "
                                      f"seed {self.seed})"],
                ["assumption term (eq 4.12)", f"{mc.assumption_mean:.4g} "
                                              f"({'holds' if self.assumption_holds else 'does NOT hold'})"],
                ["open loop, same samples", f"{self.open_loop_error:.4g}"],
                ["integer problems", self.integer_problems]]
        return html_table("sensor schedule (thesis 4.3)", rows)


def resolver_factory(plant: StochasticPlant, level_task=None, workers: int = 1,
                     scheduler: Optional[str] = None):
    """Exact re-solvers per update time: the enumeration tables / meet-in-the-middle up to
    their 40 remaining steps, beyond that one exact ``minimize error`` task per sample
    through the compiler (needs step 1's level task)."""
    from pzc.analysis.sensing_solve import Resolver
    from pzc.analysis.sensing_solve.meet_middle import MAX_MITM_M

    def make(T_u: int, samples: int):
        if plant.N - T_u <= MAX_MITM_M or level_task is None:
            return Resolver(plant.A, plant.B, plant.u_on, plant.W, plant.N - T_u, plant.x_d,
                            samples_hint=samples)
        from .milp_resolve import MilpResolver

        return MilpResolver(level_task, T_u, workers=workers, scheduler=scheduler)
    return make


class NoRoomForMeasurements(ValueError):
    """The horizon is too short for the sensor line: every measurement needs n steps
    plus the delay before the end (the task's sensor line is where to change it)."""


def plan(plant: StochasticPlant, nominal: np.ndarray, measurements: int, updates: int,
         delay: int, samples: int, seed: int, max_rises: Optional[int] = None,
         resolver_for=None) -> Schedule:
    """Steps 2 and 3 for a given open-loop sequence (step 1 is the caller's)."""
    latest = plant.N - plant.n - delay
    if latest < measurements - 1:
        raise NoRoomForMeasurements(f"{plant.N} steps leave no room for {measurements} measurement(s) "
                         f"{plant.n} steps plus a delay of {delay} before the end")
    found = scan(plant, measurements, latest=latest)
    times = found.best_times
    update_times = tuple(t + delay for t in times[-updates:]) if updates else ()
    mc = onoff_closed_loop(plant, times, nominal, samples, rng=seed, update_times=update_times,
                           max_rises=max_rises, resolver_for=resolver_for)
    base = float(open_loop(plant, nominal, samples, rng=seed).mean())
    return Schedule(plant, np.asarray(nominal), found, times, update_times, found.best_value, mc,
                    base, samples, seed)


def _pair_column(T_u: int, plant: StochasticPlant, nominal, samples: int, seed: int,
                 max_rises: Optional[int], level_task=None) -> np.ndarray:
    """Fig 4.4's column for one update time: the Monte-Carlo error for every T_l <= T_u.

    An update's re-solver depends only on the steps it leaves (N - T_u), so the pairs of a
    column share one (building its 2^m-point table is most of a pair's work), and one set
    of draws (the seed's, as for every pair). Remainders over 40 steps are re-solved
    through the compiler when ``level_task`` is given; the re-solver is built here because
    a closure does not travel to a worker process."""
    if level_task is not None and max_rises is None:
        resolver = resolver_factory(plant, level_task)(T_u, samples)
    else:
        from pzc.analysis.sensing_solve import Resolver

        resolver = Resolver(plant.A, plant.B, plant.u_on, plant.W, plant.N - T_u, plant.x_d,
                            max_rises=max_rises, samples_hint=samples)
    shared = draws(plant, samples, seed)
    column = np.full(plant.N, np.nan)
    for T_l in range(T_u + 1):
        column[T_l] = onoff_closed_loop(plant, [T_l], nominal, samples, rng=shared, update_times=[T_u],
                                        max_rises=max_rises, resolver_for=lambda T, s: resolver).mean
    return column


def brute_force_pairs(plant: StochasticPlant, nominal: np.ndarray, samples: int, seed: int,
                      max_rises: Optional[int] = None, workers: int = 1,
                      scheduler: Optional[str] = None, on_result=None, level_task=None) -> np.ndarray:
    """Fig 4.4: Monte-Carlo error for one measurement at T_l and one update at T_u >= T_l
    ((N, N) array indexed [T_l, T_u], NaN below the diagonal), every pair on the same
    random numbers; one column (update time) per task, inline, on local processes or on a
    Dask scheduler. ``level_task`` (step 1's task) lets updates with more than 40
    remaining steps run as MILP re-solves (:func:`resolver_factory`); without it they are
    refused (HorizonTooLong)."""
    from pzc.util.parallel import parallel_map

    columns = parallel_map(_pair_column, list(range(plant.N)),
                           args=(plant, nominal, samples, seed, max_rises, level_task),
                           workers=workers, scheduler=scheduler, on_result=on_result)
    return np.array(columns).T


def brute_force_problems(plant: StochasticPlant, samples: int) -> int:
    """Integer problems the brute force of Fig 4.4 solves: one per sample and pair, + step 1."""
    return 1 + samples * plant.N * (plant.N + 1) // 2


@dataclass(frozen=True)
class UpdatePlan:
    """The thesis's update-reduction procedure (4.3, step 3, case 2)."""

    update_times: tuple[int, ...]
    monte_carlo: OnOffMonteCarlo
    holds: bool
    note: str


def reduce_updates(plant: StochasticPlant, times, nominal, samples: int, seed: int, delay: int,
                   expected: float, max_rises: Optional[int] = None, resolver_for=None) -> UpdatePlan:
    """Updates at every measurement time first; if the assumption (eq 4.12) then holds at
    the final update, keep the last update alone and add, one at a time, the latest
    earlier update whose own assumption term is small, until it holds with the fewest
    updates. If it fails even with every update, the separation does not apply.
    ``resolver_for``: as for :func:`plan` (see :func:`resolver_factory`)."""
    limit = ASSUMPTION_RATIO * expected
    run = lambda ups: onoff_closed_loop(plant, times, nominal, samples, rng=seed,  # noqa: E731
                                        update_times=ups, max_rises=max_rises,
                                        resolver_for=resolver_for)
    every = sorted({t + delay for t in times})
    full = run(every)
    if full.assumption_mean > limit:
        return UpdatePlan(tuple(every), full, False,
                          f"even {len(every)} update(s), at every measurement, leave an assumption "
                          f"term of {full.assumption_mean:.4g} (> {limit:.4g}): the separation of "
                          "eq 4.12 does not hold; measurement and update times need a joint search")
    chosen = [every[-1]]
    while True:
        mc = run(chosen)
        if mc.assumption_mean <= limit:
            return UpdatePlan(tuple(chosen), mc, True, f"{len(chosen)} of {len(every)} update(s) suffice")
        earlier = [T for T in range(chosen[0] - 1, times[0] + delay - 1, -1)
                   if run([T]).assumption_mean <= limit]
        if not earlier:
            return UpdatePlan(tuple(every), full, True, "every measurement needs its update")
        chosen = sorted(chosen + [earlier[0]])


def full_measurement_mc(plant: StochasticPlant, nominal, samples: int, seed: int,
                        first: int = 8, resolver_for=None) -> tuple[np.ndarray, np.ndarray]:
    """Fig 4.2 as the thesis shows it: every state measured without noise (C = I, R = 0),
    one exact integer update at the measurement time, for T_l = first..N-1. Returns
    (eq 4.22 per T_l, the Monte-Carlo error per T_l): the formula keeps falling, the
    on-off update cannot follow it once too few steps are left. ``resolver_for``: as for
    :func:`plan` (the re-solves depend on A, B, W and x_d only, the same as ``plant``'s)."""
    from .reduced import full_measurement_curve

    full = plant.full_measurement()
    times = np.arange(first, plant.N)
    mc = np.array([onoff_closed_loop(full, [int(T)], nominal, samples, rng=seed,
                                     resolver_for=resolver_for).mean for T in times])
    return full_measurement_curve(full)[first:], mc

"""The farthest plan by a deadline, found through races to a finish.

A race for distance (``race.objective = "distance"``) is planned with a movable finish
where it can be (:mod:`planner.ocp`: the finish distance is a variable and every node of
the last phase moves with it).  On a route whose speed limit changes that cannot work: a
moving node would cross the change, and the limit it must keep would jump.  There the
race is read the other way round.  The soonest arrival ``T(D)`` at a finish ``D`` grows
with ``D`` (a plan to a farther finish passes every nearer one later or at the same
time), so the farthest finish by the deadline ``T_end`` is the largest ``D`` with
``T(D) <= T_end``.  Each ``T(D)`` is a race to a finish, planned as such on the route cut
at ``D``, so limits stay at their nodes; ``D`` is found by a safeguarded secant rule
(Illinois' variant of regula falsi) on ``T(D) - T_end`` inside a bracket that only
shrinks, which also finds a jump of ``T`` (a night that begins before the deadline).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .errors import InfeasibleError, SolverFailure

#: The search stops when the bracket is this share of the distance [-] ...
DISTANCE_TOLERANCE = 5e-5
#: ... or the arrival is this close to the deadline [s].
ARRIVAL_TOLERANCE_S = 0.5
#: At most this many races to a finish [-].
MAX_RACES = 16
#: The nearest finish tried, as a share of the route [-].
MIN_FINISH_SHARE = 1e-3


def cut_scenario(scenario, finish_m: float):
    """The scenario of a race to the finish ``finish_m`` [m]: minimum time, the control
    stops before it (a stop at the finish itself is not served)."""
    stops = [stop for stop in scenario.race.control_stops if stop.distance_km * 1000.0 < finish_m - 1.0]
    race = replace(scenario.race, objective="time", end=None, whole_laps=False, control_stops=stops, loops=[])
    return replace(scenario, race=race, route=replace(scenario.route, loop=False))


class _Search:
    """The races to a finish tried so far, and the farthest reached by the deadline."""

    def __init__(self, scenario, route, solve_to):
        self.scenario, self.route, self.solve_to = scenario, route, solve_to
        self.deadline_s = (scenario.race.end - scenario.race.start).total_seconds()
        self.tried: list[dict] = []
        self.best = None
        self.last = None

    def arrival(self, finish_m: float) -> float:
        """The soonest arrival at ``finish_m`` [m], since the start [s]; inf where none."""
        race, route = cut_scenario(self.scenario, finish_m), self.route.truncated(finish_m)
        try:
            plan = self.solve_to(race, route)
        except (InfeasibleError, SolverFailure) as error:
            self.tried.append({"distance_m": finish_m, "arrival_s": None, "why": str(error)})
            self.last = None
            return math.inf
        self.tried.append({"distance_m": finish_m, "arrival_s": plan.total_time_s})
        plan.scenario, plan.route = race, route  # the race it is, for its sheet and figures
        self.last = plan
        if plan.total_time_s <= self.deadline_s and (self.best is None or finish_m > self.best.distance_m[-1]):
            self.best = plan
        return plan.total_time_s

    def result(self, how: str):
        plan = self.best
        plan.summary_extra.update({"objective": "distance", "distance_search": self.tried, "distance_search_rule": how})
        return plan


def farthest_by_deadline(scenario, route, solve_to):
    """The plan reaching farthest along ``route`` by ``race.end``.

    Parameters
    ----------
    scenario : the scenario (``race.objective = "distance"``)
    route : the :class:`planner.route.Route` to drive (a circuit already laid out lap
        after lap)
    solve_to : ``solve_to(scenario, route) -> Plan``, the minimum-time plan of a race to
        the route's end

    Returns
    -------
    :class:`planner.plan.Plan` of the race to the farthest finish found, its summary with
    ``objective = "distance"`` and ``distance_search`` (each finish tried [m] and its
    arrival [s], null where it cannot be reached)

    Raises
    ------
    InfeasibleError
        when no finish is reached by the deadline
    """
    search = _Search(scenario, route, solve_to)
    deadline_s, length_m = search.deadline_s, route.length_m
    if search.arrival(length_m) <= deadline_s:
        return search.result("the whole route is driven by the deadline")
    # the far plan's position at the deadline: a finish there is reached sooner than that
    # plan passes it, so the answer is beyond it
    far = search.last
    low = 0.5 * length_m if far is None else float(np.interp(deadline_s, far.time_s, far.distance_m))
    low = min(max(low, MIN_FINISH_SHARE * length_m), 0.999 * length_m)
    high, high_time = length_m, math.inf if far is None else far.total_time_s
    low_time = search.arrival(low)
    while low_time > deadline_s:
        if len(search.tried) >= MAX_RACES or low <= MIN_FINISH_SHARE * length_m:
            raise InfeasibleError(
                f"no finish is reached by race.end: even {low / 1000:.3f} km "
                + ("takes longer than the race allows." if math.isfinite(low_time) else "cannot be reached.")
            )
        high, high_time = low, low_time
        low = max(0.5 * low, MIN_FINISH_SHARE * length_m)
        low_time = search.arrival(low)
    # Illinois' regula falsi on T(D) - T_end, bisection while the far end is unreachable
    f_low, f_high, kept = low_time - deadline_s, high_time - deadline_s, 0
    while (
        len(search.tried) < MAX_RACES
        and high - low > DISTANCE_TOLERANCE * high
        and deadline_s - low_time > ARRIVAL_TOLERANCE_S
    ):
        if math.isfinite(f_high):
            middle = (low * f_high - high * f_low) / (f_high - f_low)
            margin = 0.01 * (high - low)
            middle = min(max(middle, low + margin), high - margin)
        else:
            middle = 0.5 * (low + high)
        middle_time = search.arrival(middle)
        if middle_time <= deadline_s:
            low, low_time, f_low = middle, middle_time, middle_time - deadline_s
            f_high *= 0.5 if kept == 1 else 1.0
            kept = 1
        else:
            high, high_time, f_high = middle, middle_time, middle_time - deadline_s
            f_low *= 0.5 if kept == -1 else 1.0
            kept = -1
    return search.result(
        f"{len(search.tried)} races to a finish; the farthest by the deadline arrives "
        f"{deadline_s - low_time:.2f} s early, the bracket is {high - low:.1f} m wide"
    )

"""Stages with optional loops: how many times to drive each, found exactly.

The American Solar Challenge ranks a stage by the distance driven: the base route to the
stage's finish, plus loops (their own routes, leaving the base route at a point and
rejoining it there) that a team may drive up to a number of times, within the windows
and by the stage's close (``race.end``).  A choice of loop counts fixes the distance, so
the farthest plan is the choice of largest distance whose route (the base route with each
loop laid in ``n`` times where it leaves) is driven to the finish by the deadline.  Counts
are enumerated in order of falling distance and each is planned as a race to the finish;
the first that arrives in time is the optimum (every farther choice was planned and does
not arrive in time).  A choice whose route at the car's top speed, with its stops, takes
longer than the race allows is not planned (it cannot arrive).  Where even the base route
cannot be finished by the deadline, the plan is the farthest along the base route, with
no loops.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

from .errors import InfeasibleError, InputError, SolverFailure
from .farthest import cut_scenario
from .route import Route, load_route


def load_loops(scenario, base: Route, smoothing_m=None) -> list[Route]:
    """The routes of ``race.loops``, checked against the base route."""
    label = scenario.source or "scenario"
    routes = []
    for index, loop in enumerate(scenario.race.loops):
        key = f"race.loops[{index}]"
        if not 0.0 < loop.at_km * 1000.0 < base.length_m:
            raise InputError(
                f"{label}: {key}.at_km = {loop.at_km:g} is not on the base route, which is {base.length_m / 1000:.3f} km long."
            )
        route = load_route(loop.file, smoothing_m=smoothing_m, name=loop.name)
        if base.has_coordinates and not route.has_coordinates:
            raise InputError(f"{label}: {key}.file {loop.file} has no latitude_deg/longitude_deg, and the base route has them.")
        routes.append(route)
    return routes


def laid_route(base: Route, loops, routes, counts) -> Route:
    """The base route with loop ``i`` laid in ``counts[i]`` times where it leaves [-]."""
    parts, start = [], 0.0
    for loop, route, count in sorted(zip(loops, routes, counts), key=lambda item: item[0].at_km):
        at = loop.at_km * 1000.0
        if count == 0:
            continue
        if at > start:
            parts.append(base.section(start, at))
        parts.extend([route] * count)
        start = at
    parts.append(base.section(start, base.length_m))
    return Route.joined(parts, name=base.name) if len(parts) > 1 else base


def shifted_scenario(scenario, loops, routes, counts):
    """The race to the finish of the laid route: stops after a loop's point moved by the
    loops driven before them."""
    stops = []
    for stop in scenario.race.control_stops:
        added = sum(count * route.length_m for loop, route, count in zip(loops, routes, counts) if loop.at_km < stop.distance_km)
        stops.append(replace(stop, distance_km=stop.distance_km + added / 1000.0))
    return replace(scenario, race=replace(scenario.race, control_stops=stops))


def plan_with_loops(scenario, base: Route, solve_to, farthest_on, top_speed_mps: float):
    """The farthest plan of a stage with optional loops by ``race.end``.

    Parameters
    ----------
    scenario : the scenario (``race.objective = "distance"``, ``race.loops``)
    base : the base :class:`planner.route.Route`
    solve_to : ``solve_to(scenario, route) -> Plan``, a race to the route's end soonest
    farthest_on : ``farthest_on(scenario, route) -> Plan``, the farthest plan along a
        route by the deadline (used when the base route cannot be finished)
    top_speed_mps : a speed the car never passes [m s^-1] (bounds the loops worth planning)

    Returns
    -------
    :class:`planner.plan.Plan` with ``loops_driven`` (name -> count), ``distance_m`` and
    ``loops_search`` (each choice planned: counts, distance [m], arrival [s] or null)
    """
    loops = scenario.race.loops
    routes = load_loops(scenario, base, scenario.route.smoothing_m)
    deadline_s = (scenario.race.end - scenario.race.start).total_seconds()
    names = [loop.name for loop in loops]
    choices = sorted(
        itertools.product(*[range(loop.max + 1) for loop in loops]),
        key=lambda counts: (-sum(n * r.length_m for n, r in zip(counts, routes)), counts),
    )
    tried = []

    def planned(counts):
        route = laid_route(base, loops, routes, counts)
        race = cut_scenario(shifted_scenario(scenario, loops, routes, counts), route.length_m)
        try:
            plan = solve_to(race, route)
        except (InfeasibleError, SolverFailure):
            plan = None
        arrival = None if plan is None else plan.total_time_s
        if plan is not None:
            plan.scenario, plan.route = race, route  # the race it is, for its sheet and figures
        tried.append({"loops": dict(zip(names, counts)), "distance_m": route.length_m, "arrival_s": arrival})
        return plan if arrival is not None and arrival <= deadline_s else None

    def chosen(plan, counts):
        plan.summary_extra.update({
            "objective": "distance",
            "loops_driven": dict(zip(names, counts)),
            "loops_search": tried,
            "loops_rule": f"{len(tried)} choices planned, farthest first; the farthest that finishes by race.end",
        })
        return plan

    stopped_s = sum(stop.minutes * 60.0 for stop in scenario.race.control_stops)
    base_length_m = base.length_m
    for counts in choices:
        length_m = base_length_m + sum(n * r.length_m for n, r in zip(counts, routes))
        if length_m / top_speed_mps + stopped_s > deadline_s:
            continue
        plan = planned(counts)
        if plan is not None:
            return chosen(plan, counts)
    # not even the base route is finished by the deadline: as far along it as possible
    plan = farthest_on(replace(scenario, race=replace(scenario.race, loops=[])), base)
    plan.summary_extra.update({
        "loops_driven": {name: 0 for name in names},
        "loops_search": tried,
        "loops_rule": "the base route cannot be finished by race.end: the farthest plan along it, no loop",
    })
    return plan

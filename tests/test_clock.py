"""race.clock = "local": the driving window on the clock of each place (time zones).

The route runs east along -20 deg from 137.8 E across the Northern Territory's border
with Queensland (138 E), where the clock moves from UTC+9:30 to UTC+10:00 (neither keeps
daylight saving).  The window is 09:00-11:00; the race takes two days.  Every solve is
followed by the planner's re-simulation and the tests' own re-integration of each day
(``test_multiday.reintegrated_deviation``), both within 0.1 %.
"""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from planner.route import Route
from planner.scenario import scenario_from_dict
from planner.solver import SolveOptions, solve
from planner.timezones import local_time, utc_offset_s, zone_name
from test_multiday import reintegrated_deviation
from test_solve_environment import CHALLENGER_CAR

START = "2023-10-22T09:00:00+09:30"
WINDOW = ("09:00", "11:00")


def border_route() -> Route:
    longitude = np.linspace(137.8, 140.3, 126)
    return Route.from_arrays(None, np.full_like(longitude, 200.0), latitude_deg=np.full_like(longitude, -20.0),
                             longitude_deg=longitude, name="border")


ROUTE = border_route()


def plan_on(clock: str):
    scenario = scenario_from_dict({
        "route": {"builtin": "flat_track"},  # ROUTE is passed
        "car": dict(CHALLENGER_CAR),
        "battery": {"capacity_wh": 5000.0},
        "solar": {"model": "constant", "power_w": 1000.0},
        "race": {"start": START, "driving_window": list(WINDOW), "clock": clock, "max_speed_kph": 100.0},
    })
    plan = solve(scenario, ROUTE, SolveOptions(quiet=True, step_m=5_000.0))
    resimulation = plan.summary()["resimulation"]
    assert resimulation["resimulation_time_error"] <= 1e-3 and resimulation["resimulation_energy_error"] <= 1e-3
    time_gap, energy_gap = reintegrated_deviation(plan, scenario, ROUTE)
    print(f"\n{clock} clock: re-integrated time {time_gap:.2e}, energy {energy_gap:.2e}")
    assert time_gap <= 1e-3 and energy_gap <= 1e-3
    return plan


def local_clock_of_driving(plan) -> list[tuple[float, str, dt.time]]:
    """(distance [m], zone, local clock) at both ends of every interval the car drives."""
    start = dt.datetime.fromisoformat(START)
    distance, time_s = np.asarray(plan.distance_m), np.asarray(plan.time_s)
    moving = np.flatnonzero(np.diff(distance) > 0.0)
    points = []
    for k in np.unique(np.concatenate([moving, moving + 1])):
        latitude, longitude = (float(v) for v in ROUTE.position_at(distance[k]))
        moment = local_time(latitude, longitude, start + dt.timedelta(seconds=float(time_s[k])))
        points.append((float(distance[k]), zone_name(latitude, longitude), moment))
    return points


def outside_window(points) -> list:
    opening, closing = (dt.time.fromisoformat(text) for text in WINDOW)
    slack = dt.timedelta(seconds=1)
    return [(s, zone, moment.isoformat()) for s, zone, moment in points
            if not (dt.datetime.combine(moment.date(), opening, moment.tzinfo) - slack <= moment
                    <= dt.datetime.combine(moment.date(), closing, moment.tzinfo) + slack)]


def test_the_zones_of_the_route():
    """timezonefinder puts the route's two ends in the two zones, 30 minutes apart."""
    moment = dt.datetime.fromisoformat(START)
    assert zone_name(-20.0, 137.8) == "Australia/Darwin" and zone_name(-20.0, 140.3) == "Australia/Brisbane"
    assert utc_offset_s(-20.0, 140.3, moment) - utc_offset_s(-20.0, 137.8, moment) == 1800.0


@pytest.mark.slow
def test_a_race_across_a_time_zone_drives_only_inside_each_places_window():
    """On the local clock every driven node is inside 09:00-11:00 of its own place, in
    both zones; on the event clock (race.start's +09:30 everywhere) the car drives in
    Queensland after 11:00 there, which is what the local clock must prevent (so the
    check can fail)."""
    local = local_clock_of_driving(plan_on("local"))
    zones = {zone for _, zone, _ in local}
    print(f"\nlocal clock: zones driven {sorted(zones)}; last node {local[-1][2].isoformat()}")
    assert zones == {"Australia/Darwin", "Australia/Brisbane"}
    assert outside_window(local) == []
    event = outside_window(local_clock_of_driving(plan_on("event")))
    print(f"event clock: {len(event)} driven nodes outside their place's window, e.g. {event[:1]}")
    assert event, "the event clock drives outside Queensland's window"

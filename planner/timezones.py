"""Each place's own clock: UTC offsets from coordinates, and races on local clocks.

``race.clock = "local"`` puts the driving window on the clock of the place where the car
is (INTERFACE.md), as on a race that crosses time zones (the American Solar Challenge).
The zone of a place is timezonefinder's (the time-zone boundaries of OpenStreetMap,
shipped with the package, no network), its offset at a moment that of the IANA database
through :mod:`zoneinfo` (so daylight saving counts).

Where the car is when a day's window closes depends on the plan, and the plan on the
window: :func:`solve_on_local_clock` solves with the start's zone everywhere, reads the
zone of each night's place from the plan, and solves again until the zones settle.
"""

from __future__ import annotations

import datetime as _dt
import functools
from dataclasses import replace
from zoneinfo import ZoneInfo

import numpy as np

from .errors import InputError, SolverFailure
from .ocp.phases import RaceClock

#: Most solves before the zones of the nights' places must have settled [-].
MAX_LOCAL_CLOCK_ROUNDS = 4


@functools.lru_cache(maxsize=1)
def _finder():
    from timezonefinder import TimezoneFinder

    return TimezoneFinder()


def zone_name(latitude_deg: float, longitude_deg: float) -> str:
    """The IANA zone of a place, such as ``Australia/Darwin``.

    Raises
    ------
    InputError : no zone is known there (open sea)
    """
    name = _finder().timezone_at(lng=float(longitude_deg), lat=float(latitude_deg))
    if name is None:
        raise InputError(f"no time zone is known at ({latitude_deg:g}, {longitude_deg:g}) for race.clock = \"local\".")
    return name


def utc_offset_s(latitude_deg: float, longitude_deg: float, moment: _dt.datetime) -> float:
    """The UTC offset of a place's clock at an aware moment [s]."""
    offset = moment.astimezone(ZoneInfo(zone_name(latitude_deg, longitude_deg))).utcoffset()
    return offset.total_seconds()


def local_time(latitude_deg, longitude_deg, moment: _dt.datetime) -> _dt.datetime:
    """The moment on the place's own clock."""
    return moment.astimezone(ZoneInfo(zone_name(latitude_deg, longitude_deg)))


def place_offsets_of(plan, race, route) -> tuple[float, ...]:
    """UTC offsets of the start's place and of the plan's place at each day's close [s].

    Parameters
    ----------
    plan : a :class:`planner.plan.Plan` (``time_s``, ``distance_m``)
    race : the :class:`planner.scenario.Race` it was solved with (its clock)
    route : the route, with coordinates
    """
    clock = RaceClock.from_race(race)
    time_s, distance_m = np.asarray(plan.time_s, dtype=float), np.asarray(plan.distance_m, dtype=float)

    def offset_at(distance: float, since_start_s: float) -> float:
        latitude, longitude = (float(v) for v in route.position_at(distance))
        return utc_offset_s(latitude, longitude, race.start + _dt.timedelta(seconds=since_start_s))

    offsets = [offset_at(0.0, 0.0)]
    day = 0
    while clock.close_s(day) < time_s[-1]:
        close = clock.close_s(day)
        where = float(np.interp(close, time_s, distance_m)) if close > 0.0 else 0.0
        offsets.append(offset_at(where, max(close, 0.0)))
        day += 1
    return _trimmed(offsets)


def _trimmed(offsets) -> tuple[float, ...]:
    """Offsets without the trailing repeats (the last one holds beyond)."""
    offsets = list(offsets)
    while len(offsets) > 1 and offsets[-1] == offsets[-2]:
        offsets.pop()
    return tuple(offsets)


def solve_on_local_clock(solve_route, scenario, route, *arguments):
    """``solve_route(scenario, route, *arguments)``, on each place's clock where the race asks.

    With ``race.clock = "event"`` this is ``solve_route`` itself.  With ``"local"`` the
    race is solved with the start's zone for every day, the zone of each night's place is
    read from the plan, and the race is solved again with those until they settle (at
    most ``MAX_LOCAL_CLOCK_ROUNDS`` solves).  The plan's summary gets ``place_offsets_h``.

    Raises
    ------
    InputError : the route has no coordinates
    SolverFailure : the zones did not settle
    """
    race = scenario.race
    if getattr(race, "clock", "event") != "local":
        return solve_route(scenario, route, *arguments)
    if not route.has_coordinates:
        raise InputError(
            f"{scenario.source or 'scenario'}: race.clock = \"local\" needs a route with latitude_deg and longitude_deg."
        )
    latitude, longitude = (float(v) for v in route.position_at(0.0))
    offsets = (utc_offset_s(latitude, longitude, race.start),)
    for _ in range(MAX_LOCAL_CLOCK_ROUNDS):
        trial = replace(scenario, race=replace(race, place_offsets_s=offsets))
        plan = solve_route(trial, route, *arguments)
        found = place_offsets_of(plan, trial.race, route)
        if found == offsets:
            plan.summary_extra["place_offsets_h"] = [offset / 3600.0 for offset in offsets]
            return plan
        offsets = found
    raise SolverFailure(
        f"race.clock = \"local\": the time zones of the nights' places did not settle in {MAX_LOCAL_CLOCK_ROUNDS} solves."
    )

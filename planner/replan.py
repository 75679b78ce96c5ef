"""The rest of a race from where the car is: ``planner replan`` and :meth:`planner.Race.replan`.

A re-plan is a race of the one core (:func:`planner.api.solve`'s driver) on the rest of
the route, departing from the car's state:

- the route from the car's distance to the finish, as its own route starting at 0; the
  sun and wind models stay the whole route's (:class:`OffsetSolar`, :class:`OffsetWind`
  read them at the distance on the whole route), and the clock stays the race's, so
  ``time_s`` counts from ``race.start`` and the driving windows are where they were;
- the control stops still ahead, moved onto the rest of the route; a stop the car is at
  is served for the rest of its minutes first, within the driving windows as the links
  of :mod:`planner.ocp.phases` serve a stop reached in a day's last minutes;
- a clock outside the driving window: the car waits, parked, for the next opening;
- while it waits the array charges the battery as at any stop or night (the battery
  takes no more than its ceiling), and the car departs from rest.

The plan's distances are shifted back onto the whole route.

Warm-started from a previous plan, the rest is laid on what that plan knows: its nodes
from the car's place on (the place made a node), its stops and nights still ahead in
their order, and its own speeds, clocks, battery and interval forces as IPOPT's starting
point (its clock and battery moved to the car's), with the barrier started small.  The
driver then goes on as on any race: an ordering the solution presses away from is
searched further, and the check refines the mesh where the rest's re-simulation asks.
"""

from __future__ import annotations

import copy
import datetime as _dt
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .environment import models_for
from .errors import InputError
from .ocp.phases import MIN_PHASE_M, Event, Phase, RaceClock, phase_holding, position
from .problem import VehicleModel, node_speed_limits
from .route import Route
from .tables import number_column

#: A car within this of a control stop's distance is at that stop [m].
AT_STOP_M = 50.0
#: Shortest rest of a route that can be planned [m].
SHORTEST_REST_M = 100.0
#: How far above the speed limit at the car's place a given speed may be, rounding [km h^-1].
SPEED_SLACK_KPH = 0.01
#: A previous plan's speeds, lifted to this share of their median where the car was at
#: rest (its events), make the warm start's guess [-].
WARM_FLOOR_SHARE = 0.5
#: Whole-route sun and wind models kept for the next re-plan of the same race [-].
MODELS_KEPT = 2
#: (key, route, (solar, wind)), newest first.
_WHOLE_ROUTE_MODELS: list = []
#: A previous plan's node closer than this to a phase's end is dropped from its mesh (the
#: car's place, made a node, may fall just beside one) [m].
NODE_MERGE_M = 1.0
#: A car departing within this of a previous plan's clock [s] and battery (a share of the
#: capacity [-]) keeps to that plan: its multipliers then start IPOPT as well (off the
#: plan the active limits move, and the old prices mislead the barrier: the WSC from
#: half-way 2 points low and 10 minutes late took 65 iterations with them, 37 without).
ON_PLAN_CLOCK_S = 60.0
ON_PLAN_ENERGY_SHARE = 1e-3


@dataclass(frozen=True)
class CarState:
    """Where the car is, when, and how full its battery is.

    Attributes
    ----------
    distance_m : distance from the route's start [m]
    soc : state of charge [-]
    clock : the local time, with its UTC offset
    speed_mps : its speed [m s^-1], or None (free: the plan chooses)
    served_s : how long the car has been at the control stop it is at [s], or None
        (taken from the previous plan where it has one, else 0: just arrived)
    """

    distance_m: float
    soc: float
    clock: _dt.datetime
    speed_mps: float | None = None
    served_s: float | None = None


class _Offset:
    """A model of the whole route read ``offset_m`` further along it; everything else is the model's."""

    def __init__(self, base, offset_m: float):
        self.base = base
        self.offset_m = float(offset_m)

    def __getattr__(self, name):
        return getattr(self.base, name)


def whole_route_model(model):
    """The whole route's model that ``model`` reads further along (``model`` itself where it
    reads the route as it is)."""
    return model.base if isinstance(model, _Offset) else model


class OffsetSolar(_Offset):
    """A sun model read ``offset_m`` further along the whole route (the rest of a race)."""

    def power_w(self, distance_m, time_s):
        """Power into the bus while driving [W] at distance ``distance_m`` on the rest [m]."""
        return self.base.power_w(distance_m + self.offset_m, time_s)

    def stationary_power_w(self, distance_m, time_s):
        """Power into the bus while parked [W]."""
        return self.base.stationary_power_w(np.asarray(distance_m, dtype=float) + self.offset_m, time_s)

    def stationary_energy_j(self, distance_m: float, t0_s: float, t1_s: float) -> float:
        """Energy collected parked from ``t0_s`` to ``t1_s`` [J]."""
        return self.base.stationary_energy_j(float(distance_m) + self.offset_m, t0_s, t1_s)

    def stationary_energies_j(self, distance_m, t0_s, t1_s) -> np.ndarray:
        """Energies collected parked at many stops at once [J]."""
        return self.base.stationary_energies_j(np.asarray(distance_m, dtype=float) + self.offset_m, t0_s, t1_s)


class OffsetWind(_Offset):
    """A wind model read ``offset_m`` further along the whole route."""

    def velocity(self, distance_m, time_s):
        """The air's (east, north) velocity [m s^-1]."""
        return self.base.velocity(distance_m + self.offset_m, time_s)


@dataclass
class PreviousLayout:
    """What a previous plan knows of the rest of a race besides its speeds: its mesh and
    its order of events from the car's place on.

    Attributes
    ----------
    nodes_m : the plan's node distances on the rest of the route, the car's place (0) first [m]
    events : the plan's events still ahead, as (kind, distance on the rest [m], time since
        the race start [s]): ``"stop"`` (its arrival), ``"night"`` (the day's close) or
        ``"night_at_stop"`` (its arrival)
    arrival_s : the plan's arrival at the finish, since the race start [s]
    values : the plan's own values along the rest (:class:`PreviousValues`), or None
    multipliers : the plan's multipliers on the rest's distances
        (:class:`planner.ocp.multipliers.RaceMultipliers`; a plan in memory), or None
    """

    nodes_m: np.ndarray
    events: list
    arrival_s: float
    values: object = None
    multipliers: object = None

    @classmethod
    def of(cls, profile: dict, summary: dict | None, offset_m: float, departure_s: float, route_length_m: float):
        """The layout of a previous plan (its ``profile.csv`` columns and ``summary.json``)
        on the rest of the route from ``offset_m`` [m], for a car departing at
        ``departure_s`` [s]; None when the summary does not tell its events."""
        if summary is None:
            return None
        distance = np.asarray(profile["distance_m"], dtype=float) - offset_m
        if abs(float(distance[-1]) - (route_length_m - offset_m)) > 1.0 or float(distance[0]) > NODE_MERGE_M:
            return None  # a plan of another route, of a race for distance, or from beyond the car
        if summary.get("interleaved_midpoints"):
            # a Hermite-Simpson plan's rows alternate node and midpoint within each phase
            edges = np.r_[0, np.flatnonzero(np.diff(distance) == 0.0) + 1, distance.size]
            distance = np.concatenate([distance[a:b:2] for a, b in zip(edges[:-1], edges[1:])])
        nodes = np.unique(np.r_[0.0, distance[distance > NODE_MERGE_M]])
        events = []
        for entry in summary.get("stops", []):
            at = float(entry["distance_m"]) - offset_m
            if at > AT_STOP_M:
                events.append(("night_at_stop" if entry.get("overnight") else "stop", at, float(entry["arrival_time_s"])))
        for entry in summary.get("days", []):
            at, close = float(entry["end_distance_m"]) - offset_m, float(entry["end_time_s"])
            if entry.get("stopped_at") == "roadside" and at > 0.0 and close > departure_s:
                events.append(("night", at, close))
        return cls(nodes, sorted(events, key=lambda e: (e[1], e[2])), float(profile["time_s"][-1]))

    def lay(self, ctx):
        """(ordering, day ends [m], phases) of the rest of the race on the previous plan's
        mesh, or None when its events do not fit this race (then the driver lays its own)."""

        if ctx.end_s is not None:
            return None  # a race for distance ends where the clock says, not at the finish
        clock = ctx.clock
        day_of = lambda time_s: next(d for d in range(clock.first_day, clock.first_day + 400) if clock.close_s(d) >= time_s - 1e-6)
        ordering, nights, day = [], {}, clock.first_day
        for kind, at, time_s in self.events:
            if time_s <= clock.since_s or day_of(time_s) != day:
                return None  # the car's clock is past the event's, or puts it on another day
            stop = None
            if kind != "night":
                matches = [k for k, spec in enumerate(ctx.stops) if abs(spec.distance_m - at) <= 1.0]
                if len(matches) != 1:
                    return None
                stop = matches[0]
            else:
                nights[day] = at
            ordering.append(Event(kind, day, stop))
            day += kind != "stop"
        if sorted(e.stop for e in ordering if e.stop is not None) != list(range(len(ctx.stops))):
            return None
        if ctx.clock.window_s is None and nights:
            return None
        events = [Event("start", clock.first_day)] + ordering + [Event("finish", day)]
        phases, day = [], clock.first_day
        for a, b in zip(events[:-1], events[1:]):
            s0, s1 = position(ctx, a, nights), position(ctx, b, nights)
            if s1 - s0 < MIN_PHASE_M + 1.0 and ("night" in (a.kind, b.kind)):
                return None  # a day end pressed to its shortest: the ordering is the driver's to choose
            inside = self.nodes_m[(self.nodes_m > s0 + NODE_MERGE_M) & (self.nodes_m < s1 - NODE_MERGE_M)]
            if inside.size < 2:
                return None
            nodes = np.r_[s0, inside, s1]
            phases.append(Phase(a, b, day, (nodes - s0) / (s1 - s0)))
            day += b.kind in ("night", "night_at_stop")
        return tuple(ordering), nights, phases


@dataclass
class MidRaceStart:
    """How the rest of a race starts (:func:`planner.api.race_context`'s ``start``).

    Attributes
    ----------
    full_route : the whole route
    offset_m : where the rest of the route begins on it [m]
    departure_s : when the car departs, since the race start [s]
    warm_speed : a previous plan's speed along the rest of the route, [m] -> [m s^-1], or None
    layout : a previous plan's mesh and order of events (:class:`PreviousLayout`), or None
    """

    full_route: Route
    offset_m: float
    departure_s: float
    warm_speed: object = None
    layout: PreviousLayout | None = None

    def models(self, scenario, horizon_s: float):
        """The whole route's sun and wind, read on the rest of it (built once a process
        for the same sun, air, route and reach: successive re-plans of a race share them)."""
        key = (copy.deepcopy(scenario.solar), copy.deepcopy(scenario.environment), scenario.race.start, scenario.race.stationary_tilt_deg, float(horizon_s))
        for entry_key, route, models in _WHOLE_ROUTE_MODELS:
            if route is self.full_route and entry_key == key:
                break
        else:
            models = models_for(scenario, self.full_route, horizon_s)
            _WHOLE_ROUTE_MODELS.insert(0, (key, self.full_route, models))
            del _WHOLE_ROUTE_MODELS[MODELS_KEPT:]
        solar, wind = models
        return OffsetSolar(solar, self.offset_m), OffsetWind(wind, self.offset_m)


def rest_of_route(route: Route, from_m: float) -> Route:
    """The route from ``from_m`` to its end, as a route starting at 0 [m]."""
    distance = np.asarray(route.distance_m, dtype=float)
    ahead = distance > from_m + 1e-6
    points = np.r_[from_m, distance[ahead]]
    latitude = longitude = None
    if route.has_coordinates:
        latitude, longitude = route.position_at(points)
    return Route.from_arrays(
        points - from_m,
        route.elevation_at(points),
        speed_limit_kph=route.speed_limit_at(points),
        latitude_deg=latitude,
        longitude_deg=longitude,
        name=f"{route.name or 'route'} from km {from_m / 1000.0:g}",
        source=route.source,
    )


def _windows(clock):
    """The driving windows from calendar day 0 on, (opening, closing) since the race start [s]."""
    day = 0
    while True:
        yield clock.open_s(day), clock.close_s(day)
        day += 1


def serve(clock, at_s: float, parked_s: float) -> float:
    """When a car parked from ``at_s`` [s] has been parked ``parked_s`` [s] of driving-window
    time, since the race start [s]: the minutes of a stop count only while the window is
    open (the rest is served the next morning), and a car outside the window waits for
    the next opening."""
    if clock.window_s is None:
        return at_s + parked_s
    time, remaining = at_s, parked_s
    for opening, closing in _windows(clock):
        if closing <= time:
            continue
        time = max(time, opening)
        if time + remaining <= closing:
            return time + remaining
        remaining -= closing - time
        time = closing
    raise AssertionError("unreachable")  # pragma: no cover


@dataclass
class Departure:
    """When and how the car leaves its present place.

    Attributes
    ----------
    time_s : since the race start [s]; energy_j : battery then [J]
    waited_s : parked from the given clock to the departure [s]
    charge_j : what the battery took meanwhile [J]
    stop : name of the control stop being served, or None; stop_left_s : its minutes still to serve [s]
    """

    time_s: float
    energy_j: float
    waited_s: float
    charge_j: float
    stop: str | None
    stop_left_s: float


def _label(scenario) -> str:
    return str(scenario.source or "scenario")


def check_state(scenario, route: Route, state: CarState) -> float:
    """Refuse a state the race cannot be planned from (one sentence); the clock since the race start [s]."""
    label, race, battery = _label(scenario), scenario.race, scenario.battery
    if scenario.route.loop:
        raise InputError(f"{label}: a circuit (route.loop = true) cannot be re-planned yet; solve it again instead.")
    if not 0.0 <= state.distance_m <= route.length_m - SHORTEST_REST_M:
        raise InputError(
            f"--at-km {state.distance_m / 1000.0:g} is not on the route before its finish "
            f"(0 to {(route.length_m - SHORTEST_REST_M) / 1000.0:g} km)."
        )
    if not battery.min_soc <= state.soc <= min(1.0, battery.max_soc):
        raise InputError(f"--soc {state.soc:g} is outside [{battery.min_soc:g}, {min(1.0, battery.max_soc):g}] (battery.min_soc to full).")
    if race.start is None or race.start.utcoffset() is None:
        raise InputError(f"{label}: a re-plan needs race.start with a UTC offset, such as 2023-10-22T08:30:00+09:30.")
    if state.clock.utcoffset() is None:
        raise InputError(f"--clock {state.clock.isoformat()} has no UTC offset; give one, such as {race.start.isoformat()}.")
    since = (state.clock - race.start).total_seconds()
    if since < 0.0:
        raise InputError(f"--clock {state.clock.isoformat()} is before race.start ({race.start.isoformat()}).")
    if race.objective == "distance" and since >= (race.end - race.start).total_seconds():
        raise InputError(f"--clock {state.clock.isoformat()} is not before race.end ({race.end.isoformat()}).")
    if state.speed_mps is not None:
        given = state.speed_mps * 3.6
        if not np.isfinite(given):
            raise InputError(f"--speed-kph {given:g} is not a speed; give the car's speed in km/h.")
        if given < 0.0:
            raise InputError(f"--speed-kph {given:g} is negative.")
        limit = float(node_speed_limits(route, [state.distance_m], race.max_speed_kph)[0]) * 3.6
        if given > limit + SPEED_SLACK_KPH:
            # the plan keeps the limits from its first node on: it cannot start above them
            raise InputError(
                f"--speed-kph {given:g} is above the speed limit at km {state.distance_m / 1000.0:g} "
                f"({limit:g} km/h, the route's and race.max_speed_kph); give at most that."
            )
    if state.served_s is not None:
        minutes = state.served_s / 60.0
        if not (np.isfinite(minutes) and minutes >= 0.0):
            raise InputError(f"--served-min {minutes:g} is not a number of minutes at least 0.")
        if stop_here(scenario, state.distance_m) is None:
            raise InputError(
                f"--served-min is given, but km {state.distance_m / 1000.0:g} is not at a control stop "
                f"(within {AT_STOP_M:g} m of one); leave it out there."
            )
    return since


def stop_here(scenario, distance_m: float):
    """The control stop the car is at (within ``AT_STOP_M``), or None."""
    for stop in scenario.race.control_stops:
        if abs(stop.distance_km * 1000.0 - distance_m) <= AT_STOP_M:
            return stop
    return None


def served_from_plan(summary: dict | None, stop, since_s: float) -> float | None:
    """How long the car has been at ``stop`` by ``since_s`` [s] according to a previous
    plan's summary (its arrival there), or None when the plan does not place it there."""
    for entry in (summary or {}).get("stops", []):
        if abs(float(entry["distance_m"]) - stop.distance_km * 1000.0) <= AT_STOP_M:
            arrival, departure = float(entry["arrival_time_s"]), float(entry["departure_time_s"])
            if arrival <= since_s <= departure:
                return since_s - arrival
    return None


def read_previous_plan(folder) -> tuple[dict[str, np.ndarray], dict | None]:
    """A previous plan's ``profile.csv`` columns (and its ``summary.json``, where there is one).

    Raises
    ------
    InputError : the folder has no readable ``profile.csv`` with distance and speed columns
    """
    import json

    import pandas as pd

    folder = Path(folder)
    profile = folder / "profile.csv"
    if not profile.is_file():
        raise InputError(f"--from {folder}: there is no profile.csv in it (give the folder of a plan written by solve or replan).")
    try:
        frame = pd.read_csv(profile)
    except (OSError, ValueError) as error:
        raise InputError(f"{profile}: cannot be read as a CSV ({error}).") from None
    for column in ("distance_m", "speed_mps", "time_s"):
        if column not in frame:
            raise InputError(f"{profile}: has no column {column}.")
        number_column(frame, column, str(profile))
    if len(frame) < 2:
        raise InputError(f"{profile}: has fewer than two rows; give the folder of a plan written by solve or replan.")
    columns = {name: frame[name].to_numpy(dtype=float) for name in frame.columns if frame[name].dtype.kind in "fi"}
    summary = None
    summary_path = folder / "summary.json"
    if summary_path.is_file():
        try:
            summary = json.loads(summary_path.read_text())
        except (OSError, ValueError):
            summary = None
    return columns, summary


def profile_energy_j(profile: dict, capacity_j: float) -> np.ndarray:
    """A previous plan's battery energy at its rows [J]: its ``battery_energy_wh``, or its
    SOC times ``capacity_j`` [J] where it has none."""
    return profile["battery_energy_wh"] * 3600.0 if "battery_energy_wh" in profile else profile["soc"] * capacity_j


def keeps_to_plan(profile: dict, distance_m: float, time_s: float, energy_j: float, capacity_j: float) -> bool:
    """True when a car at ``distance_m`` [m] departing at ``time_s`` [s] with ``energy_j``
    [J] is where a previous plan (its ``profile.csv`` columns) has it, within
    ``ON_PLAN_CLOCK_S`` and ``ON_PLAN_ENERGY_SHARE`` of ``capacity_j`` [J] (at an event,
    anywhere between its arrival and departure)."""
    distance = np.asarray(profile["distance_m"], dtype=float)
    energy = profile_energy_j(profile, capacity_j)
    first = int(np.clip(np.searchsorted(distance, distance_m, side="left"), 1, distance.size - 1))
    last = int(np.clip(np.searchsorted(distance, distance_m, side="right"), 1, distance.size - 1))
    near = lambda column, k: float(np.interp(distance_m, distance[k - 1 : k + 1], np.asarray(column, dtype=float)[k - 1 : k + 1]))
    clocks = sorted(near(profile["time_s"], k) for k in (first, last))
    energies = sorted(near(energy, k) for k in (first, last))
    return (
        clocks[0] - ON_PLAN_CLOCK_S <= time_s <= clocks[1] + ON_PLAN_CLOCK_S
        and energies[0] - ON_PLAN_ENERGY_SHARE * capacity_j <= energy_j <= energies[1] + ON_PLAN_ENERGY_SHARE * capacity_j
    )


def warm_speed_function(profile: dict[str, np.ndarray], offset_m: float):
    """A previous plan's speed along the rest of the route, [m] -> [m s^-1]: interpolated
    in distance, lifted to ``WARM_FLOOR_SHARE`` of its median where the plan was at rest."""
    distance, speed = profile["distance_m"], np.maximum(profile["speed_mps"], 0.0)
    least = WARM_FLOOR_SHARE * float(np.median(speed[speed > 0.0])) if np.any(speed > 0.0) else 1.0
    return lambda s: np.maximum(np.interp(np.asarray(s, dtype=float) + offset_m, distance, speed), least)


class PreviousValues:
    """A previous plan's own values along the rest of the route, phase by phase (a warm
    start's primal guess): speed, time, energy and the forces,
    interpolated in distance within the plan's phase that holds the nodes, its clock and
    battery moved to the phase's start (a car late or short of charge).

    Parameters
    ----------
    profile : the plan's ``profile.csv`` columns (:func:`read_previous_plan`)
    offset_m : where the rest of the route begins on the whole route [m]
    capacity_j : the battery's capacity [J]
    midpoints : the plan's rows alternate nodes and interval middles (Hermite-Simpson), its
        forces the nodes' own; otherwise each row's force is held over the interval it starts
    """

    FORCES = {"drive": "motor_drive_force_n", "regen": "regen_force_n", "brake": "brake_force_n"}

    def __init__(self, profile: dict, offset_m: float, capacity_j: float, midpoints: bool = False):
        self.midpoints = bool(midpoints)
        distance = np.asarray(profile["distance_m"], dtype=float) - offset_m
        energy = profile_energy_j(profile, capacity_j)
        columns = {"speed": profile["speed_mps"], "time": profile["time_s"], "energy": energy}
        columns.update({name: profile.get(column, profile.get("drive_force_n") if name == "drive" else None) for name, column in self.FORCES.items()})
        self.length_m = float(distance[-1])
        cuts = np.flatnonzero(np.diff(distance) == 0.0) + 1
        edges = np.r_[0, cuts, distance.size]
        self.phases = [
            (distance[a:b], {name: np.asarray(values, dtype=float)[a:b] for name, values in columns.items() if values is not None})
            for a, b in zip(edges[:-1], edges[1:])
            if b - a > 1
        ]

    def __call__(self, nodes_m, time_s: float, energy_j: float) -> dict:
        nodes = np.asarray(nodes_m, dtype=float)
        distance, columns = phase_holding(self.phases, nodes)
        # read on the plan's phase stretched onto this one (a day's end moves); the first
        # phase from the car's place, the others from their event
        low, high = (float(nodes[0]) if nodes[0] < NODE_MERGE_M else float(distance[0])), float(distance[-1])
        stretch = 1.0
        if high > low:
            stretch = float(nodes[-1] - nodes[0]) / (high - low)  # at the plan's speeds, time and energy go as the length
            nodes = low + (nodes - nodes[0]) / stretch
        at = lambda name: np.interp(nodes, distance, columns[name])
        time, energy = at("time"), at("energy")
        values = {"speed": np.maximum(at("speed"), 0.0), "time": time_s + stretch * (time - time[0])}
        # a battery fuller or emptier than planned: the difference spent evenly over the rest of the route
        rest = max(self.length_m - float(nodes_m[0]), 1.0)
        taper = np.clip((self.length_m - np.asarray(nodes_m, dtype=float)) / rest, 0.0, 1.0)
        values["energy"] = energy[0] + stretch * (energy - energy[0]) + (energy_j - energy[0]) * taper
        middles = 0.5 * (nodes[1:] + nodes[:-1])
        forces = [name for name in self.FORCES if name in columns]
        if self.midpoints:
            # Hermite-Simpson: the forces at the nodes and at the intervals' middles (rows of their own)
            values["controls"] = {name: np.maximum(at(name), 0.0) for name in forces}
            values["controls"].update({f"{name}_mid": np.maximum(np.interp(middles, distance, columns[name]), 0.0) for name in forces})
            values["controls"]["speed_mid"] = np.maximum(np.interp(middles, distance, columns["speed"]), 0.0)
        else:
            # each interval holds the force of the plan's interval its middle lies in (a node
            # laid by tau may land a hair before the plan's own)
            left = np.clip(np.searchsorted(distance, middles, side="right") - 1, 0, distance.size - 1)
            values["controls"] = {name: np.maximum(columns[name][left], 0.0) for name in forces}
        return values


def departure(scenario, route: Route, state: CarState, since_s: float, summary: dict | None = None) -> Departure:
    """When the car leaves and with what battery: the rest of the stop it is at, the wait
    for the driving window, the charge collected meanwhile (see the module docstring)."""
    clock = RaceClock.from_race(scenario.race)
    battery = scenario.battery
    stop = stop_here(scenario, state.distance_m)
    left = 0.0
    if stop is not None:
        served = state.served_s
        if served is None:
            served = served_from_plan(summary, stop, since_s)
        left = max(stop.minutes * 60.0 - (served or 0.0), 0.0)
    leave = serve(clock, since_s, left)
    energy = state.soc * battery.capacity_j
    charge = 0.0
    if leave > since_s and scenario.race.charge_while_stopped:
        solar, wind = models_for(scenario, route, leave + 3600.0)
        parked = VehicleModel(scenario, solar, wind).solar_model
        offered = float(parked.stationary_energy_j(state.distance_m, since_s, leave))
        ceiling = max(battery.max_soc * battery.capacity_j, energy)
        charge = min(energy + offered, ceiling) - energy
    name = None if stop is None or left <= 0.0 else (stop.name or f"stop at km {stop.distance_km:g}")
    return Departure(leave, energy + charge, leave - since_s, charge, name, left)


def rest_of_scenario(scenario, state: CarState, dep: Departure):
    """The scenario of the rest of the race: the battery, start speed and stops from the car's place."""
    race, battery = scenario.race, scenario.battery
    offset_km = state.distance_m / 1000.0
    ahead = [
        replace(stop, distance_km=stop.distance_km - offset_km, name=stop.name or f"stop at km {stop.distance_km:g}")
        for stop in race.control_stops
        if stop.distance_km * 1000.0 > state.distance_m + AT_STOP_M
    ]
    if dep.waited_s > 0.0:
        initial = 0.0  # parked: it departs from rest
    else:
        initial = "free" if state.speed_mps is None else state.speed_mps * 3.6
    final = race.final_speed_kph
    if final == "initial":
        if race.initial_speed_kph == "free":
            raise InputError(
                f"{_label(scenario)}: race.final_speed_kph = \"initial\" with a free start speed cannot be re-planned "
                "(the start's speed is not known); give race.final_speed_kph a number."
            )
        final = race.initial_speed_kph
    rest_race = replace(race, initial_speed_kph=initial, final_speed_kph=final, control_stops=ahead)
    rest_battery = replace(battery, initial_soc=dep.energy_j / battery.capacity_j)
    return replace(scenario, race=rest_race, battery=rest_battery)


def shift_plan(plan, offset_m: float) -> None:
    """Put a plan of the rest of a route back onto the whole route (distances +``offset_m``)."""
    plan.distance_m = np.asarray(plan.distance_m, dtype=float) + offset_m
    if plan.multipliers is not None:
        plan.multipliers = plan.multipliers.shifted(offset_m)
    for entry in plan.summary_extra.get("days", []):
        entry["start_distance_m"] += offset_m
        entry["end_distance_m"] += offset_m
    for entry in plan.summary_extra.get("stops", []):
        entry["distance_m"] += offset_m
    for entry in plan.summary_extra.get("resimulation", {}).get("phases", []):
        entry["start_distance_m"] += offset_m
        entry["end_distance_m"] += offset_m


def layout_use(layout, plan, fallback) -> str:
    """How the re-plan used the previous plan's mesh and ordering, in words."""
    if layout is None:
        return "none"
    if fallback is not None:
        return f"not used: the solve on it failed ({fallback}); laid anew"
    return "used" if plan.summary_extra.get("mesh_from_previous_plan") else "not used: its events do not fit the state; laid anew"

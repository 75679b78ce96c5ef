"""A race as phases joined by links: the clock, the events, the route and the parked charge.

A *phase* is one driving stretch: its nodes are ``s = s0 + tau (s1 - s0)`` on a fixed
``tau`` grid, its ends fixed (the start, a control stop, the finish) or movable (a day's
end, where the clock says).  A *link* is what happens at an event between two phases:

``stop``            a control stop at its fixed distance, served within one day:
                    ``t+ = t- + minutes``, ``E+ = E- + Q_stop(t-)``.
``night``           the end of a day at a distance ``s_d`` that is a decision variable:
                    ``t- = close_d``, ``t+ = open_{d+1}``, ``E+ = E- + Q_night_d(s_d)``.
``deadline``        the end of a race for distance, where the clock reaches ``race.end``
                    (or the day's close before it): its distance is a decision variable,
                    the objective; the car need not be at rest there.
``night_at_stop``   the day ends at a control stop reached during its last ``minutes``:
                    ``close_d - minutes <= t- <= close_d``; the remaining minutes are
                    served the next morning, ``t+ = open_{d+1} + (t- + minutes - close_d)``,
                    ``E+ = E- + Q_split(t-)``.

The car is at rest at every event.  ``Q`` is the charge the array gives while parked
(:class:`ParkedCharge`); the battery takes less only where it is full.  A one-stretch
race is one phase and no links.
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import mesh as mesh_module
from .. import physics
from ..errors import InputError
from ..problem import Boundary, Stretch, VehicleModel, node_speed_limits, race_speeds

#: Spacing of the heading B-splines along the route (with wind) [m].
ROUTE_SPLINE_STEP_M = 1000.0
#: Spacing of the overnight-charge B-spline along the route [m]; the clear-sky sun varies
#: on its own 20 km grid, so 10 km resolves it.
NIGHT_CHARGE_STEP_M = 10_000.0
#: How far the overnight-charge table of a night reaches on either side of the first
#: guess of where that day ends [m]; the day end is bounded to it.
NIGHT_CHARGE_REACH_M = 400_000.0
#: Spacing of the stop-charge B-splines in arrival time [s]: the clear-sky sun's own
#: time step; the charge of a stop, an integral over its minutes, is smoother still.
STOP_CHARGE_STEP_S = 600.0
#: Margin of the charge tables beyond the times a stop can be reached [s].
CHARGE_TABLE_MARGIN_S = 3600.0
#: Shortest driving phase next to a movable day end [m]; a day end pressed to it changes
#: the ordering of events.
MIN_PHASE_M = 500.0
#: Largest rise per distance a movable phase's interval may take at a trial point [-]
#: (no road comes near it; beyond 1 the road angle has no sine).
MAX_CLIMB = 0.9
#: The key of a distance race's end among the movable ends (the days' ends are keyed by day).
DEADLINE = "deadline"
#: Over the last END_ZONE_M of a phase that ends at rest at an event the step is at most
#: END_STEP_M: without regeneration the optimum coasts to the stop over a kilometre or
#: two, and the trapezoidal rule with interval-constant forces needs short intervals there [m].
END_ZONE_M = 2500.0
END_STEP_M = 100.0


# ---- the clock -------------------------------------------------------------------------
def _clock_seconds(text: str) -> float:
    """Seconds after midnight of an ``HH:MM`` string [s]."""
    hours, minutes = text.split(":")
    return 3600.0 * int(hours) + 60.0 * int(minutes)


@dataclass
class RaceClock:
    """Driving windows as elapsed seconds since the race start.

    The window is on the local clock of ``race.start``'s UTC offset, or (``race.clock =
    "local"``) on the clock of the place: day ``d`` opens on the clock of the place where
    the car stands (the start, or where day ``d - 1`` closed) and closes on the clock of
    the place where the car is then (``place_offsets_s``, found by
    :func:`planner.timezones.solve_on_local_clock`).  Without a window there is one day,
    open from the start with no end.  A race planned from mid-route (``planner replan``)
    keeps the race's clock and departs at ``since_s``.

    Attributes
    ----------
    start : race start with its UTC offset, or None
    window_s : (opening, closing) in seconds after local midnight, or None [s]
    since_s : earliest departure, since the race start [s] (0 for the whole race)
    place_offsets_s : UTC offsets of the start's place, then of the place of each day's
        close, the last repeated beyond; empty for race.start's offset everywhere [s]
    """

    start: _dt.datetime | None
    window_s: tuple[float, float] | None
    since_s: float = 0.0
    place_offsets_s: tuple[float, ...] = ()

    @classmethod
    def from_race(cls, race, since_s: float = 0.0) -> "RaceClock":
        """The clock of a :class:`planner.scenario.Race`, departing at ``since_s`` [s]."""
        window = None
        if race.driving_window is not None:
            window = tuple(_clock_seconds(text) for text in race.driving_window)
        offsets = tuple(getattr(race, "place_offsets_s", ())) if getattr(race, "clock", "event") == "local" else ()
        return cls(start=race.start, window_s=window, since_s=float(since_s), place_offsets_s=offsets)

    def _midnight(self) -> _dt.datetime:
        return self.start.replace(hour=0, minute=0, second=0, microsecond=0)

    def _window_moment_s(self, day: int, seconds: float, place: int) -> float:
        """``seconds`` after midnight of day ``day`` on the clock of place ``place``, since the start [s]."""
        moment = self._midnight() + _dt.timedelta(days=day, seconds=seconds)
        if self.place_offsets_s:
            offset = self.place_offsets_s[min(place, len(self.place_offsets_s) - 1)]
            moment = moment.replace(tzinfo=_dt.timezone(_dt.timedelta(seconds=offset)))
        return (moment - self.start).total_seconds()

    def open_s(self, day: int) -> float:
        """Opening of the window of calendar day ``day`` (0 = the start's date) [s]."""
        if self.window_s is None:
            return 0.0
        return self._window_moment_s(day, self.window_s[0], day)

    def close_s(self, day: int) -> float:
        """Closing of the window of calendar day ``day`` [s]; infinite without a window."""
        if self.window_s is None:
            return math.inf
        return self._window_moment_s(day, self.window_s[1], day + 1)

    @property
    def first_day(self) -> int:
        """The first calendar day whose window closes after the departure [-]."""
        day = 0
        while self.close_s(day) <= self.since_s:
            day += 1
        return day

    def departure_s(self, day: int) -> float:
        """Earliest departure on calendar day ``day``: its opening, not before the start [s]."""
        return max(self.since_s, self.open_s(day))

    def iso(self, time_s: float) -> str | None:
        """Local clock at ``time_s`` after the start, ISO 8601 with offset, or None."""
        if self.start is None or self.start.utcoffset() is None:
            return None
        return (self.start + _dt.timedelta(seconds=float(time_s))).isoformat(timespec="seconds")

    def local_hours(self, time_s) -> np.ndarray | None:
        """Local clock hours after midnight at ``time_s`` after the start [h], or None."""
        if self.start is None:
            return None
        offset = (self.start - self._midnight()).total_seconds()
        return np.mod(np.asarray(time_s, dtype=float) + offset, 86400.0) / 3600.0


# ---- events --------------------------------------------------------------------------
@dataclass(frozen=True)
class Event:
    """One event between two driving phases.

    Attributes
    ----------
    kind : "stop", "night" or "night_at_stop" (and "start", and "finish" or "deadline" at the ends)
    day : calendar day whose driving the event ends or interrupts [-]
    stop : index of the control stop (stop and night_at_stop), else None
    """

    kind: str
    day: int
    stop: int | None = None


def describe_ordering(ordering, stops) -> str:
    """The ordering in words, e.g. ``"Katherine, night 0, Daly Waters (night 1)"``."""
    words = []
    for event in ordering:
        if event.kind == "stop":
            words.append(stops[event.stop].name)
        elif event.kind == "night":
            words.append(f"night {event.day}")
        else:
            words.append(f"{stops[event.stop].name} (night {event.day})")
    return ", ".join(words) or "no events"


@dataclass
class StopSpec:
    """A control stop in SI units.

    Attributes
    ----------
    distance_m : where it is [m]
    duration_s : how long the car must stay [s]
    name : its name
    """

    distance_m: float
    duration_s: float
    name: str


def stops_of(scenario, route) -> list[StopSpec]:
    """The scenario's control stops, checked against the route."""
    stops = []
    label = scenario.source or "scenario"
    for index, stop in enumerate(sorted(scenario.race.control_stops, key=lambda s: s.distance_km)):
        distance = stop.distance_km * 1000.0
        if distance >= route.length_m:
            raise InputError(
                f"{label}: race.control_stops[{index}]: distance_km = {stop.distance_km:g} is not before the end of the "
                f"route ({route.length_m / 1000.0:g} km)."
            )
        stops.append(StopSpec(distance, stop.minutes * 60.0, stop.name or f"stop at km {stop.distance_km:g}"))
    return stops


# ---- the route as smooth functions of distance ---------------------------------------
class RouteSplines:
    """The route for symbolic node distances: interval grades from the route's own
    polyline, and the heading as cubic B-splines of distance.

    The heading (needed only with wind) is splined through its sine and cosine on a
    ``ROUTE_SPLINE_STEP_M`` grid.  Numeric nodes use the route itself.

    Parameters
    ----------
    route : :class:`planner.route.Route`
    with_heading : also build the heading
    step_m : heading grid spacing [m]
    """

    def __init__(self, route, with_heading: bool, step_m: float = ROUTE_SPLINE_STEP_M):
        length = route.length_m
        self.route = route
        self._east = self._north = None
        if with_heading:
            count = max(4, int(math.ceil(length / step_m)))
            step = length / count
            coarse = np.linspace(-2.0 * step, length + 2.0 * step, count + 5)
            radians = np.radians(route.heading_at(coarse))
            self._east = ca.interpolant("route_heading_east", "bspline", [coarse], np.sin(radians))
            self._north = ca.interpolant("route_heading_north", "bspline", [coarse], np.cos(radians))

    def interval_grade_rad(self, distance, guess_m):
        """Mean road angle [rad] of each interval between consecutive node distances [m] (a row).

        ``guess_m``: the nodes' guessed distances [m].  The elevation is the route's own
        there (linear between its points, as the check drives it), moved along the
        route's segment there: exact while a node stays on that segment, and so an
        interval's work against gravity is exact wherever its ends are on their
        segments.  (An elevation B-spline rounds the route's grade changes: a plan that
        coasts through them is charged nothing where the route climbs more than the
        spline, and credited where it climbs less, an energy error that no refinement
        removes; moved by the spline's change, a day's end that moved a few segments
        left its nodes' grade changes off by the spline's rounding.)  Nodes that moved
        off their segments are laid again where they are (:func:`planner.ocp.drive.settled`).
        """
        # exact while a node stays on its guess's segment of the route's polyline
        guess = np.asarray(guess_m, dtype=float)
        at_guess = np.asarray(self.route.elevation_at(guess), dtype=float)
        slope = self.route.segment_grade_at(guess)
        elevation = ca.DM(at_guess).T + ca.DM(slope).T * (distance - ca.DM(guess).T)
        rise, run = elevation[:, 1:] - elevation[:, :-1], distance[:, 1:] - distance[:, :-1]
        # IPOPT's trial points may squeeze an interval under its rise (the guess's elevation
        # correction stays with the node): arcsin of more than 1 is NaN, which ends the solve
        return physics.climb_angle(ca.fmin(ca.fmax(rise / run, -MAX_CLIMB), MAX_CLIMB))

    def heading_deg(self, distance):
        """Heading [deg] at symbolic node distances [m] (a row)."""
        east, north = self._apply(self._east, distance), self._apply(self._north, distance)
        return ca.atan2(east, north) * (180.0 / np.pi)

    @staticmethod
    def _apply(function, distance):
        row = ca.reshape(distance, 1, distance.numel())
        return function.map(row.numel())(row)


# ---- charge collected while parked ----------------------------------------------------
class ParkedCharge:
    """Energy the array collects while the car is parked, as smooth tables.

    ``stop(k, d)`` and ``split(k, d)`` are functions of the arrival time at stop ``k`` on
    calendar day ``d``; ``night(d)`` is a function of where day ``d`` ends.  Each is a cubic
    B-spline through values of ``solar_model.stationary_energy_j``; all are zero when
    ``race.charge_while_stopped`` is false.

    Parameters
    ----------
    solar_model : object with ``stationary_energy_j(distance_m, t0_s, t1_s)``
    clock : :class:`RaceClock`
    stops : list of :class:`StopSpec`
    length_m : route length [m]
    enabled : charge while stopped
    horizon_s : latest time a stop may be reached without a driving window [s]
    """

    def __init__(self, solar_model, clock: RaceClock, stops, length_m: float, enabled: bool, horizon_s: float):
        self.solar_model = solar_model
        self.clock = clock
        self.stops = stops
        self.length_m = length_m
        self.enabled = enabled
        self.horizon_s = horizon_s
        self._cache: dict = {}

    def energy_j(self, distance_m: float, t0_s: float, t1_s: float) -> float:
        """Charge collected parked at ``distance_m`` from ``t0_s`` to ``t1_s`` [J]."""
        if not self.enabled or t1_s <= t0_s:
            return 0.0
        return float(self.solar_model.stationary_energy_j(float(distance_m), float(t0_s), float(t1_s)))

    def energies_j(self, distance_m, t0_s, t1_s) -> np.ndarray:
        """:meth:`energy_j` of many stops at once (arrays of one length) [J], in one call of
        the sun where its model can (a table's values: a call per value cost a warm re-plan
        0.3 s)."""
        distance, start, end = np.broadcast_arrays(*(np.asarray(x, dtype=float).ravel() for x in (distance_m, t0_s, t1_s)))
        if not self.enabled:
            return np.zeros(distance.size)
        charging = end > start
        energies = np.zeros(distance.size)
        many = getattr(self.solar_model, "stationary_energies_j", None)
        if many is None:
            energies[charging] = [self.energy_j(*stop) for stop in zip(distance[charging], start[charging], end[charging])]
        elif np.any(charging):
            energies[charging] = many(distance[charging], start[charging], end[charging])
        return energies

    @property
    def time_dependent(self) -> bool:
        """True when the parked charge depends on the clock (otherwise one value serves)."""
        return bool(getattr(self.solar_model, "time_dependent", True))

    def _table(self, name, grid, values):
        return ca.interpolant(name, "bspline", [np.asarray(grid, dtype=float)], np.asarray(values, dtype=float))

    def _arrival_table(self, name, first_s, last_s, energies_of):
        """Charge against the arrival time: a B-spline, or one value for a clock-free sun.
        ``energies_of``: the charges [J] of an array of arrival times [s]."""
        if not self.time_dependent:
            value = float(energies_of(np.array([float(first_s)]))[0])
            return lambda arrival_s: value + 0.0 * arrival_s
        first, last = first_s - CHARGE_TABLE_MARGIN_S, last_s + CHARGE_TABLE_MARGIN_S
        count = max(4, int(math.ceil((last - first) / STOP_CHARGE_STEP_S)))
        times = np.linspace(first, last, count + 1)
        return self._table(name, times, energies_of(times))

    def stop(self, k: int, day: int):
        """Charge [J] of a whole stop ``k`` served on calendar day ``day``, of the arrival time [s]."""
        key = ("stop", k, day)
        if key not in self._cache:
            stop = self.stops[k]
            close = self.clock.close_s(day)
            last = close - stop.duration_s if math.isfinite(close) else self.horizon_s
            self._cache[key] = self._arrival_table(
                f"stop_charge_{k}_{day}",
                self.clock.departure_s(day),
                last,
                lambda t: self.energies_j(stop.distance_m, t, t + stop.duration_s),
            )
        return self._cache[key]

    def split_energy_j(self, k: int, day: int, arrival_s: float) -> float:
        """Charge [J] at stop ``k`` reached on day ``day`` in its last minutes: from the
        arrival to the end of the remaining minutes served the next morning."""
        return float(self.split_energies_j(k, day, np.array([float(arrival_s)]))[0])

    def split_energies_j(self, k: int, day: int, arrival_s) -> np.ndarray:
        """:meth:`split_energy_j` of an array of arrival times [s] -> [J]."""
        stop = self.stops[k]
        arrival = np.asarray(arrival_s, dtype=float)
        departure = self.clock.open_s(day + 1) + arrival + stop.duration_s - self.clock.close_s(day)
        return self.energies_j(stop.distance_m, arrival, departure)

    def split(self, k: int, day: int):
        """Charge [J] of stop ``k`` ending day ``day`` (see :meth:`split_energy_j`), of the arrival time [s]."""
        key = ("split", k, day)
        if key not in self._cache:
            close = self.clock.close_s(day)
            self._cache[key] = self._arrival_table(
                f"split_charge_{k}_{day}", close - self.stops[k].duration_s, close, lambda t: self.split_energies_j(k, day, t)
            )
        return self._cache[key]

    def night_energy_j(self, day: int, distance_m: float) -> float:
        """Charge [J] parked at ``distance_m`` from the close of ``day`` to the next opening."""
        return self.energy_j(distance_m, self.clock.close_s(day), self.clock.open_s(day + 1))

    def night(self, day: int, around_m: float | None = None, span_m: tuple | None = None):
        """Charge [J] of the night after calendar day ``day``, of where the day ends [m].

        The table reaches ``NIGHT_CHARGE_REACH_M`` either side of ``around_m`` (the guess
        of the day's end, given when the table is first asked for; built again when a
        later guess falls near its edge), or over ``span_m`` (low, high) [m] where given
        (an NLP laid as one before).  :meth:`night_range` gives its reach.
        """
        key = ("night", day)
        if span_m is not None and self._cache.get(("night_range", day)) != tuple(span_m):
            self._cache.pop(key, None)
        if key in self._cache:
            low, high = self._cache[("night_range", day)]
            margin = 0.25 * NIGHT_CHARGE_REACH_M
            inside = around_m is None or low + margin <= around_m <= high - margin
            if inside or low <= 0.0 and high >= self.length_m:
                return self._cache[key]
        centre = 0.5 * self.length_m if around_m is None else float(around_m)
        low = max(centre - NIGHT_CHARGE_REACH_M, 0.0)
        high = min(centre + NIGHT_CHARGE_REACH_M, self.length_m)
        if span_m is not None:
            low, high = (float(x) for x in span_m)
        count = max(4, int(math.ceil((high - low) / NIGHT_CHARGE_STEP_M)))
        spacing = (high - low) / count
        grid = np.linspace(low - 2.0 * spacing, high + 2.0 * spacing, count + 5)
        values = self.energies_j(np.clip(grid, 0.0, self.length_m), self.clock.close_s(day), self.clock.open_s(day + 1))
        self._cache[key] = self._table(f"night_charge_{day}", grid, values)
        self._cache[("night_range", day)] = (low, high)
        return self._cache[key]

    def night_range(self, day: int, default=None) -> tuple[float, float]:
        """Distances [m] the night table of ``day`` covers; ``default`` before it is built."""
        return self._cache.get(("night_range", day), default)


# ---- the race -------------------------------------------------------------------------
@dataclass
class RaceContext:
    """Everything about a race that stays fixed while the solver works on it.

    Attributes
    ----------
    scenario, route, model : the scenario, its :class:`planner.route.Route`, the
        :class:`planner.problem.VehicleModel`
    clock : :class:`RaceClock`
    stops : list of :class:`StopSpec`
    charges : :class:`ParkedCharge`
    step_m : target collocation step [m]
    capacity_j, initial_energy_j, min_energy_j, max_energy_j, final_min_energy_j : battery [J]
    initial_speed_mps : fixed start speed [m s^-1] or None (free)
    final_speed : fixed finish speed [m s^-1], None (free) or "initial"
    min_speed_mps : least speed while driving, away from the ramps at the events [m s^-1]
    horizon_s : how far the sun's tables reach [s]
    end_s : the deadline of a race for distance [s], None for a race to the finish
    options : the driver's :class:`planner.ocp.drive.SolveOptions`
    warm_speed : a previous plan's speed as a function of distance on this route
        [m] -> [m s^-1], tried as the first start (a re-plan), or None
    warm_layout : a previous plan's mesh, ordering and values (a re-plan's
        :class:`planner.replan.PreviousLayout`: ``lay(ctx)`` gives (ordering, day ends [m],
        phases) or None when they do not fit; ``values`` its primal guess), or None
    reporter : called as ``reporter(stage, **facts)`` at each stage of the solve
        (:class:`planner.progress.ProgressReporter`), or None
    """

    scenario: object
    route: object
    model: VehicleModel
    clock: RaceClock
    stops: list
    charges: ParkedCharge
    step_m: float
    capacity_j: float
    initial_energy_j: float
    min_energy_j: float
    max_energy_j: float
    final_min_energy_j: float
    initial_speed_mps: float | None
    final_speed: float | str | None
    min_speed_mps: float
    horizon_s: float
    end_s: float | None = None
    options: object = None
    warm_speed: object = None
    warm_layout: object = None
    reporter: object = None
    _splines: RouteSplines | None = field(default=None, repr=False)
    #: the cruise simulation's cells by their longest [m], built on first use (:mod:`planner.ocp.guesses`)
    cruise_terrain: object = field(default=None, repr=False)

    @classmethod
    def create(cls, scenario, route, model: VehicleModel, step_m: float, horizon_s: float, options=None, start_s: float = 0.0) -> "RaceContext":
        """The context of a scenario on a route with its models and the driver's options,
        departing ``start_s`` after the race start [s] (a race planned from mid-route)."""
        clock = RaceClock.from_race(scenario.race, start_s)
        label = scenario.source or "scenario"
        if clock.window_s is not None and (clock.start is None or clock.start.utcoffset() is None):
            raise InputError(
                f"{label}: race.driving_window needs race.start with a UTC offset, such as 2023-10-22T08:30:00+09:30."
            )
        stops = stops_of(scenario, route)
        if clock.window_s is not None:
            window = clock.window_s[1] - clock.window_s[0]
            for stop in stops:
                if stop.duration_s >= window:
                    raise InputError(
                        f"{label}: race.control_stops: the stop '{stop.name}' lasts {stop.duration_s / 60:g} minutes, "
                        "not less than the driving window."
                    )
        battery = scenario.battery
        capacity = battery.capacity_j
        initial, final = race_speeds(scenario.race)
        charges = ParkedCharge(
            model.solar_model, clock, stops, route.length_m, scenario.race.charge_while_stopped, horizon_s
        )
        return cls(
            scenario=scenario,
            route=route,
            model=model,
            clock=clock,
            stops=stops,
            charges=charges,
            step_m=float(step_m),
            capacity_j=capacity,
            initial_energy_j=battery.initial_soc * capacity,
            min_energy_j=battery.min_soc * capacity,
            max_energy_j=battery.max_soc * capacity,
            final_min_energy_j=battery.final_soc * capacity,
            initial_speed_mps=initial,
            final_speed=final,
            min_speed_mps=float(scenario.race.min_speed_kph) / 3.6,
            horizon_s=horizon_s,
            end_s=None if scenario.race.objective != "distance" else (scenario.race.end - scenario.race.start).total_seconds(),
            options=options,
        )

    @property
    def length_m(self) -> float:
        """Route length [m]."""
        return self.route.length_m

    def report(self, stage: str, **facts) -> None:
        """Tell the reporter (if any) that a stage of the solve is done."""
        if self.reporter is not None:
            self.reporter(stage, **facts)

    @property
    def has_events(self) -> bool:
        """True for a race in days, with control stops, or for distance (a movable end)."""
        return self.clock.window_s is not None or bool(self.stops) or self.end_s is not None

    def closing_s(self, day: int) -> float:
        """When driving ends on calendar day ``day``: its window's close, or the deadline before it [s]."""
        close = self.clock.close_s(day)
        return close if self.end_s is None else min(close, self.end_s)

    @property
    def splines(self) -> RouteSplines:
        """The route's B-splines, for phases whose ends move (built on first use)."""
        if self._splines is None:
            self._splines = RouteSplines(self.route, with_heading=not self.model.calm)
        return self._splines

    def speed_limits(self, nodes_m, reach_m=None) -> np.ndarray:
        """Speed bound at nodes [m s^-1] (:func:`planner.problem.node_speed_limits`); with
        ``reach_m`` [m] (one per node), the lowest bound within that distance either side."""
        limits = node_speed_limits(self.route, nodes_m, self.scenario.race.max_speed_kph)
        if reach_m is None:
            return limits
        nodes_m = np.asarray(nodes_m, dtype=float)
        changes = self.route.speed_limit_changes()
        for change, at in zip(changes, node_speed_limits(self.route, changes, self.scenario.race.max_speed_kph)):
            near = np.abs(nodes_m - change) <= reach_m
            limits[near] = np.minimum(limits[near], at)
        return limits

    def stretch(self, nodes_m) -> Stretch:
        """The route sampled at numeric nodes: grades, exact interval grades, limits, heading."""
        nodes_m = np.asarray(nodes_m, dtype=float)
        route = self.route
        midpoints = 0.5 * (nodes_m[1:] + nodes_m[:-1])
        return Stretch(
            distance_m=nodes_m,
            grade_rad=physics.grade_angle(route.grade_at(nodes_m)),
            speed_limit_mps=self.speed_limits(nodes_m),
            heading_deg=route.heading_at(nodes_m) if route.has_coordinates else None,
            elevation_m=route.elevation_at(nodes_m),
            mean_grade_rad=physics.climb_angle(route.mean_grade_between(nodes_m[:-1], nodes_m[1:])),
            midpoint_grade_rad=physics.grade_angle(route.grade_at(midpoints)),
            midpoint_heading_deg=route.heading_at(midpoints) if route.has_coordinates else None,
        )


# ---- phases and links -----------------------------------------------------------------
@dataclass
class Phase:
    """One driving stretch between two events.

    Attributes
    ----------
    start, end : the events before and after it
    day : calendar day it is driven on [-]
    tau : node positions as fractions of the phase [-]
    """

    start: Event
    end: Event
    day: int
    tau: np.ndarray = field(repr=False)

    @property
    def movable(self) -> bool:
        """True when an end of the phase is a day's end or a deadline, a decision variable."""
        return "night" in (self.start.kind, self.end.kind) or self.end.kind == "deadline"


def phase_holding(phases, nodes_m):
    """Of ``phases``, pairs (node distances [m], values), the one whose stretch holds the
    middle of ``nodes_m`` [m] (or lies nearest it): where a solved phase is read for a
    phase laid anew on another mesh."""
    middle = 0.5 * (float(nodes_m[0]) + float(nodes_m[-1]))
    return min(phases, key=lambda phase: max(phase[0][0] - middle, middle - phase[0][-1], 0.0))


def position(ctx: RaceContext, event: Event, nights: dict) -> float:
    """Distance of an event [m]: fixed, or the current value of a day end."""
    if event.kind == "start":
        return 0.0
    if event.kind == "finish":
        return ctx.length_m
    if event.kind == "deadline":
        return float(nights[DEADLINE])
    if event.kind == "night":
        return float(nights[event.day])
    return ctx.stops[event.stop].distance_m


def phase_mesh(ctx: RaceContext, start: Event, end: Event, length_m: float, s0: float) -> np.ndarray:
    """Node offsets of a phase from its start [m].

    Speed-limit changes are nodes (on phases with fixed ends) with the mesh graded down
    around them and at the phase's start; a phase that ends at rest at an event has
    short intervals over its last ``END_ZONE_M`` and is graded at its end, and so is the
    finish of a race in days at a free speed (where the optimum spends the car's kinetic
    energy; a one-stretch race leaves that to the refinement, as its tests were measured).
    """
    breaks, refine = [], [0.0]
    if "night" not in (start.kind, end.kind) and end.kind != "deadline":
        breaks = [c - s0 for c in ctx.route.speed_limit_changes() if s0 < c < s0 + length_m]
        refine += breaks
    if end.kind not in ("finish", "deadline"):
        fine = min(END_STEP_M, ctx.step_m)
        breaks = breaks + list(length_m - np.arange(fine, min(END_ZONE_M, length_m), fine))
    if end.kind != "finish" or (ctx.has_events and not isinstance(ctx.final_speed, float)):
        refine.append(length_m)
    return mesh_module.build_mesh(length_m, ctx.step_m, breaks, refine)


def phases_of(ctx: RaceContext, ordering, nights: dict) -> list[Phase]:
    """The phases of an ordering of events, with their ``tau`` grids from the current positions."""
    day = ctx.clock.first_day
    events = [Event("start", day)] + list(ordering)
    last_day = day + sum(1 for e in ordering if e.kind != "stop")
    events.append(Event("finish" if ctx.end_s is None else "deadline", last_day))
    phases = []
    for a, b in zip(events[:-1], events[1:]):
        s0, s1 = position(ctx, a, nights), position(ctx, b, nights)
        movable = "night" in (a.kind, b.kind) or b.kind == "deadline"
        nodes = phase_mesh(ctx, a, b, max(s1 - s0, MIN_PHASE_M) if movable else s1 - s0, s0)
        phases.append(Phase(a, b, day, nodes / nodes[-1]))
        if b.kind in ("night", "night_at_stop"):
            day += 1
    return phases


def phase_boundary(ctx: RaceContext, phase_index: int, count: int, time_s: float, energy_j: float) -> Boundary:
    """Speeds and battery of phase ``phase_index`` of ``count`` from its start state.

    Every phase but the first starts at rest and every phase but the last ends at rest.
    """
    first, last = phase_index == 0, phase_index == count - 1
    initial = ctx.initial_speed_mps if first else 0.0
    if first:
        time_s = max(time_s, ctx.clock.since_s)  # a race planned from mid-route departs then
    final = ctx.final_speed if last else 0.0
    if final == "initial" and ctx.initial_speed_mps is not None:
        final = float(ctx.initial_speed_mps)  # a lap from a fixed start speed: that speed (or the limit there)
    elif final == "initial" and not first:
        final = None  # a lap over several phases from a free start: the race joins the two ends
    return Boundary(
        initial_speed_mps=initial,
        final_speed=final,
        start_time_s=time_s,
        initial_energy_j=energy_j,
        min_energy_j=ctx.min_energy_j,
        max_energy_j=ctx.max_energy_j,
        final_min_energy_j=ctx.final_min_energy_j if last else ctx.min_energy_j,
    )


def link_time(ctx: RaceContext, event: Event, arrival_s):
    """Departure time after an event, from the arrival time [s] (numbers or CasADi)."""
    clock = ctx.clock
    if event.kind == "stop":
        return arrival_s + ctx.stops[event.stop].duration_s
    if event.kind == "night":
        return clock.open_s(event.day + 1) + 0.0 * arrival_s
    duration = ctx.stops[event.stop].duration_s
    return clock.open_s(event.day + 1) + arrival_s + duration - clock.close_s(event.day)


def link_charge(ctx: RaceContext, event: Event, arrival_s, position_m, guessing: bool = False):
    """Charge the array gives at an event [J], from the arrival time and the position.

    ``guessing`` (numeric position of a first guess) lets a night's table be laid around it.
    """
    if event.kind == "stop":
        return ctx.charges.stop(event.stop, event.day)(arrival_s)
    if event.kind == "night":
        return ctx.charges.night(event.day, position_m if guessing else None)(position_m)
    return ctx.charges.split(event.stop, event.day)(arrival_s)

"""Multi-day racing: driving windows, overnight stops and control stops in one optimisation.

A long solar race is driven in days.  The car drives inside a daily window (World Solar
Challenge: 08:00 to 17:00), stops wherever it is when the window closes, charges from its
array until the next morning, and halts for a set time at each control stop, charging
there too.  Where each day ends is a result of the plan.

Formulation
-----------
The race is cut at its *events* into *phases*, each a driving stretch with its own
distance-domain collocation (the trapezoidal transcription of :mod:`planner.transcription`):

``stop``            a control stop at its fixed distance, served within one day:
                    ``t+ = t- + minutes``, ``E+ <= E- + Q_stop(t-)``.
``night``           the end of a day at a distance ``s_d`` that is a decision variable:
                    ``t- = close_d`` (the clock reaches the window's end there),
                    ``t+ = open_{d+1}``, ``E+ <= E- + Q_night_d(s_d)``.
``night_at_stop``   the day ends at a control stop reached during its last ``minutes``:
                    ``close_d - minutes <= t- <= close_d``; the stop's remaining time is
                    served the next morning, ``t+ = open_{d+1} + (t- + minutes - close_d)``,
                    ``E+ <= E- + Q_split(t-)``.

The car is at rest at every event (standing starts, stops to zero).  A phase next to a
``night`` has nodes ``s = s0 + tau (s1 - s0)`` on a fixed ``tau`` grid, and its route
data are smooth functions of distance evaluated at those symbolic nodes (a B-spline of
elevation through every route point, whose change over an interval gives that interval's
mean grade, so gravity's work is exact wherever the nodes are; B-splines of the heading's
sine and cosine where there is wind; the sun's own spline in distance and time), so the
boundary moves smoothly.  ``Q`` is the charge collected while parked, from the solar
model's ``stationary_energy_j``: tabulated against the arrival time for a stop (cubic
B-spline in ``t``) and against the distance for a night (B-spline in ``s``).  The ``<=``
lets a full battery refuse charge (curtailment); whenever the battery has room the optimum
collects all of it.  The objective is the arrival time at the finish, elapsed since the
start with nights and stops.

Which control stops fall on which day is discrete.  A first cruise simulation (the fastest
constant speed whose battery stays above its floor, day by day) gives the first *ordering*
of events; after each solve an event that presses against a neighbour changes the
ordering (a day end pressed against a stop becomes a ``night_at_stop``; a
``night_at_stop`` reached at ``close - minutes`` becomes a stop followed by a day end
further on, one reached at ``close`` a day end before the stop; a last day pressed to
nothing is dropped) and the problem is solved again from the previous plan, until the
ordering is stable (or two orderings press towards each other: the better is kept).
Each phase of the final plan is re-simulated from its own start state
(:func:`check_phases`); the summed deviations must be within 0.1 % of the driving time
and of the energy throughput, with the mesh refined where they are not.

Rules assumed (see ``README-multiday.md``): the window is on the clock of ``race.start``'s
UTC offset; the car stops at the window's end exactly (the WSC's 10-minute allowance to
find a camp site is repaid the next morning, so it changes nothing here and is not
modelled); a control stop reached in the last ``minutes`` of a day ends that day and its
remaining minutes are served the next morning; the auxiliary load draws only while
driving; while parked the array charges at ``race.stationary_tilt_deg`` when
``race.charge_while_stopped``.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import time as _time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import mesh as mesh_module
from . import physics
from .errors import InfeasibleError, InputError, SolverFailure
from .guess import boundary_ramps, interval_controls, limited_profile, speed_envelope
from .plan import J_PER_WH, Plan
from .problem import (
    CREEP_SPEED,
    KPH,
    OVERLAP_PENALTY,
    Boundary,
    Stretch,
    VehicleModel,
    node_speed_limits,
    race_speeds,
)
from .resimulate import resimulate
from .transcription import Scales, new_program, trapezoidal_interval_function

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
#: Over the last END_ZONE_M of a phase that ends at rest the step is at most END_STEP_M:
#: without regeneration the optimum coasts to the stop over a kilometre or two, and the
#: trapezoidal rule with interval-constant forces needs short intervals to follow it [m].
END_ZONE_M = 2500.0
END_STEP_M = 100.0
#: A movable bound counts as pressed when within this of its limit [m] or [s].
PRESSED_M = 1.0
PRESSED_S = 1.0
#: Most orderings of events tried [-].
MAX_ORDERINGS = 8
#: Most days a race may take [-].
MAX_DAYS = 40
#: Rounds of mesh refinement of the final ordering, and the share of a failing phase's
#: intervals halved in each [-].
MAX_REFINEMENTS = 3
REFINED_SHARE = 0.5
#: Accepted re-simulation deviation of each phase (``planner.solver.RESIMULATION_TOLERANCE``);
#: a phase beyond it is solved again on a refined mesh [-].
PHASE_TOLERANCE = 1e-3
#: IPOPT's bound_push and bound_frac [-] (see _ipopt).
BOUND_PUSH = 1e-6
#: Scale of the day-end distance variables [m].
POSITION_SCALE_M = 1.0e4


# ======================================================================================
# The clock
# ======================================================================================
def _clock_seconds(text: str) -> float:
    """Seconds after midnight of an ``HH:MM`` string [s]."""
    hours, minutes = text.split(":")
    return 3600.0 * int(hours) + 60.0 * int(minutes)


@dataclass
class RaceClock:
    """Driving windows as elapsed seconds since the race start.

    The window is on the local clock of ``race.start``'s UTC offset.  Without a window
    there is one day, open from the start with no end.

    Attributes
    ----------
    start : race start with its UTC offset, or None
    window_s : (opening, closing) in seconds after local midnight, or None [s]
    """

    start: _dt.datetime | None
    window_s: tuple[float, float] | None

    @classmethod
    def from_race(cls, race) -> "RaceClock":
        """The clock of a :class:`planner.scenario.Race`."""
        window = None
        if race.driving_window is not None:
            window = tuple(_clock_seconds(text) for text in race.driving_window)
        return cls(start=race.start, window_s=window)

    def _midnight(self) -> _dt.datetime:
        return self.start.replace(hour=0, minute=0, second=0, microsecond=0)

    def open_s(self, day: int) -> float:
        """Opening of the window of calendar day ``day`` (0 = the start's date) [s]."""
        if self.window_s is None:
            return 0.0
        moment = self._midnight() + _dt.timedelta(days=day, seconds=self.window_s[0])
        return (moment - self.start).total_seconds()

    def close_s(self, day: int) -> float:
        """Closing of the window of calendar day ``day`` [s]; infinite without a window."""
        if self.window_s is None:
            return math.inf
        moment = self._midnight() + _dt.timedelta(days=day, seconds=self.window_s[1])
        return (moment - self.start).total_seconds()

    @property
    def first_day(self) -> int:
        """The first calendar day whose window closes after the start [-]."""
        day = 0
        while self.close_s(day) <= 0.0:
            day += 1
        return day

    def departure_s(self, day: int) -> float:
        """Earliest departure on calendar day ``day``: its opening, not before the start [s]."""
        return max(0.0, self.open_s(day))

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


# ======================================================================================
# Events and orderings
# ======================================================================================
@dataclass(frozen=True)
class Event:
    """One event between two driving phases.

    Attributes
    ----------
    kind : "stop", "night" or "night_at_stop" (and "start", "finish" at the ends)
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


def _stops_of(scenario, route) -> list[StopSpec]:
    """The scenario's control stops, checked against the route."""
    stops = []
    for index, stop in enumerate(sorted(scenario.race.control_stops, key=lambda s: s.distance_km)):
        distance = stop.distance_km * 1000.0
        if distance >= route.length_m:
            raise InputError(
                f"race.control_stops[{index}]: distance_km = {stop.distance_km:g} is not before the end of the "
                f"route ({route.length_m / 1000.0:g} km)."
            )
        stops.append(StopSpec(distance, stop.minutes * 60.0, stop.name or f"stop at km {stop.distance_km:g}"))
    return stops


# ======================================================================================
# Smooth route functions of distance
# ======================================================================================
class RouteSplines:
    """Elevation (and heading) as cubic B-splines of distance, for numeric and symbolic nodes.

    The elevation spline passes through every point of the route (held level one step
    beyond each end); an interval's mean road angle from its elevation change makes the
    work against gravity exact over the interval wherever its ends are.  The heading
    (needed only with wind) is splined through its sine and cosine on a
    ``ROUTE_SPLINE_STEP_M`` grid.

    Parameters
    ----------
    route : :class:`planner.route.Route`
    with_heading : also build the heading
    step_m : heading grid spacing [m]
    """

    def __init__(self, route, with_heading: bool, step_m: float = ROUTE_SPLINE_STEP_M):
        length = route.length_m
        distance = np.asarray(route.distance_m, dtype=float)
        spacing = float(np.min(np.diff(distance)))
        edge = [-2.0 * spacing, -spacing], [length + spacing, length + 2.0 * spacing]
        grid = np.concatenate([edge[0], distance, edge[1]])
        elevation = np.concatenate([np.full(2, route.elevation_m[0]), route.elevation_m, np.full(2, route.elevation_m[-1])])
        self.route = route
        self.length_m = length
        self._elevation = ca.interpolant("route_elevation_m", "bspline", [grid], elevation)
        self._heading = None
        if with_heading:
            count = max(4, int(math.ceil(length / step_m)))
            step = length / count
            coarse = np.linspace(-2.0 * step, length + 2.0 * step, count + 5)
            radians = np.radians(route.heading_at(coarse))
            self._east = ca.interpolant("route_heading_east", "bspline", [coarse], np.sin(radians))
            self._north = ca.interpolant("route_heading_north", "bspline", [coarse], np.cos(radians))
            self._heading = True

    def interval_grade_rad(self, distance):
        """Mean road angle [rad] of each interval between consecutive node distances [m]."""
        if isinstance(distance, (ca.MX, ca.SX)):
            elevation = self._apply(self._elevation, distance)
            rise, run = elevation[:, 1:] - elevation[:, :-1], distance[:, 1:] - distance[:, :-1]
            return physics.climb_angle(rise / run)
        nodes = np.asarray(distance, dtype=float)
        return physics.climb_angle(self.route.mean_grade_between(nodes[:-1], nodes[1:]))

    def heading_deg(self, distance):
        """Heading [deg] at node distances [m], or None without heading."""
        if self._heading is None:
            return None
        east, north = self._apply(self._east, distance), self._apply(self._north, distance)
        if isinstance(east, np.ndarray):
            return np.degrees(np.arctan2(east, north)) % 360.0
        return ca.atan2(east, north) * (180.0 / np.pi)

    @staticmethod
    def _apply(function, distance):
        if isinstance(distance, (ca.MX, ca.SX)):
            row = ca.reshape(distance, 1, distance.numel())
            return function.map(row.numel())(row)
        values = np.asarray(distance, dtype=float)
        return np.asarray(function.map(values.size)(values.reshape(1, -1))).ravel()


# ======================================================================================
# Charge collected while parked
# ======================================================================================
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

    @property
    def time_dependent(self) -> bool:
        """True when the parked charge depends on the clock (otherwise one value serves)."""
        return bool(getattr(self.solar_model, "time_dependent", True))

    def _time_table(self, name, times, values):
        return ca.interpolant(name, "bspline", [np.asarray(times, dtype=float)], np.asarray(values, dtype=float))

    def _arrival_table(self, name, first_s, last_s, energy_of):
        """Charge against the arrival time: a B-spline, or one value for a clock-free sun."""
        if not self.time_dependent:
            value = energy_of(first_s)
            return lambda arrival_s: value + 0.0 * arrival_s
        times = self._arrival_grid(first_s, last_s)
        return self._time_table(name, times, [energy_of(t) for t in times])

    def _arrival_grid(self, first_s: float, last_s: float) -> np.ndarray:
        first, last = first_s - CHARGE_TABLE_MARGIN_S, last_s + CHARGE_TABLE_MARGIN_S
        count = max(4, int(math.ceil((last - first) / STOP_CHARGE_STEP_S)))
        return np.linspace(first, last, count + 1)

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
                lambda t: self.energy_j(stop.distance_m, t, t + stop.duration_s),
            )
        return self._cache[key]

    def split_energy_j(self, k: int, day: int, arrival_s: float) -> float:
        """Charge [J] at stop ``k`` reached on day ``day`` in its last minutes: from the
        arrival to the end of the remaining minutes served the next morning."""
        stop = self.stops[k]
        departure = self.clock.open_s(day + 1) + arrival_s + stop.duration_s - self.clock.close_s(day)
        return self.energy_j(stop.distance_m, arrival_s, departure)

    def split(self, k: int, day: int):
        """Charge [J] of stop ``k`` ending day ``day`` (see :meth:`split_energy_j`), of the arrival time [s]."""
        key = ("split", k, day)
        if key not in self._cache:
            close = self.clock.close_s(day)
            self._cache[key] = self._arrival_table(
                f"split_charge_{k}_{day}",
                close - self.stops[k].duration_s,
                close,
                lambda t: self.split_energy_j(k, day, t),
            )
        return self._cache[key]

    def night_energy_j(self, day: int, distance_m: float) -> float:
        """Charge [J] parked at ``distance_m`` from the close of ``day`` to the next opening."""
        return self.energy_j(distance_m, self.clock.close_s(day), self.clock.open_s(day + 1))

    def night(self, day: int, around_m: float | None = None) -> ca.Function:
        """Charge [J] of the night after calendar day ``day``, of where the day ends [m].

        The table reaches ``NIGHT_CHARGE_REACH_M`` either side of ``around_m`` (the guess
        of the day's end, given when the table is first asked for; built again when a
        later guess falls near its edge).  :meth:`night_range` gives its reach.
        """
        key = ("night", day)
        if key in self._cache:
            low, high = self._cache[("night_range", day)]
            inside = around_m is None or low + 0.25 * NIGHT_CHARGE_REACH_M <= around_m <= high - 0.25 * NIGHT_CHARGE_REACH_M
            if inside or low <= 0.0 and high >= self.length_m:
                return self._cache[key]
        centre = 0.5 * self.length_m if around_m is None else float(around_m)
        low = max(centre - NIGHT_CHARGE_REACH_M, 0.0)
        high = min(centre + NIGHT_CHARGE_REACH_M, self.length_m)
        count = max(4, int(math.ceil((high - low) / NIGHT_CHARGE_STEP_M)))
        spacing = (high - low) / count
        grid = np.linspace(low - 2.0 * spacing, high + 2.0 * spacing, count + 5)
        values = [self.night_energy_j(day, min(max(s, 0.0), self.length_m)) for s in grid]
        self._cache[key] = self._time_table(f"night_charge_{day}", grid, values)
        self._cache[("night_range", day)] = (low, high)
        return self._cache[key]

    def night_range(self, day: int, default=None) -> tuple[float, float]:
        """Distances [m] the night table of ``day`` covers; ``default`` before it is built."""
        return self._cache.get(("night_range", day), default)


# ======================================================================================
# The race context
# ======================================================================================
@dataclass
class _Race:
    """Everything fixed while the ordering of events changes."""

    scenario: object
    route: object
    model: VehicleModel
    clock: RaceClock
    stops: list
    charges: ParkedCharge
    splines: RouteSplines
    step_m: float
    capacity_j: float
    initial_energy_j: float
    min_energy_j: float
    max_energy_j: float
    final_min_energy_j: float
    initial_speed_mps: float | None
    final_speed: float | str | None
    quiet: bool

    @property
    def length_m(self) -> float:
        """Route length [m]."""
        return self.route.length_m


def _speed_limits(ctx: _Race, nodes_m: np.ndarray) -> np.ndarray:
    """Speed bound at nodes [m s^-1] (:func:`planner.problem.node_speed_limits`)."""
    return node_speed_limits(ctx.route, nodes_m, ctx.scenario.race.max_speed_kph)


def _stretch(ctx: _Race, nodes_m: np.ndarray) -> Stretch:
    """The route at numeric nodes, through the same splines the NLP uses."""
    nodes_m = np.asarray(nodes_m, dtype=float)
    return Stretch(
        distance_m=nodes_m,
        grade_rad=physics.grade_angle(ctx.route.grade_at(nodes_m)),
        speed_limit_mps=_speed_limits(ctx, nodes_m),
        heading_deg=ctx.splines.heading_deg(nodes_m),
        elevation_m=ctx.route.elevation_at(nodes_m),
    )


# ======================================================================================
# The first ordering: a cruise simulated day by day
# ======================================================================================
@dataclass
class CruiseRun:
    """A constant-speed race simulated event by event.

    Attributes
    ----------
    speed_mps : the cruise speed [m s^-1]
    ordering : the events met, in order
    night_m : where each day ended, by calendar day [m]
    lowest_margin_j : least battery energy above the floor anywhere, and the final energy
        above its floor (the smaller) [J]; negative when the battery runs short
    finish_s : arrival at the finish [s], inf when the race took too many days
    """

    speed_mps: float
    ordering: tuple
    night_m: dict
    lowest_margin_j: float
    finish_s: float


class _CruiseTrack:
    """The route cut into cells for the cruise simulation, with cumulative time and traction energy."""

    def __init__(self, ctx: _Race, cruise_mps: float):
        route, model = ctx.route, ctx.model
        length = ctx.length_m
        cells = max(8, int(math.ceil(length / ctx.step_m)))
        points = [np.linspace(0.0, length, cells + 1), [s.distance_m for s in ctx.stops], route.speed_limit_changes()]
        grid = np.unique(np.concatenate([np.asarray(p, dtype=float) for p in points]))
        middle = 0.5 * (grid[1:] + grid[:-1])
        speed = np.minimum(cruise_mps, _speed_limits(ctx, middle))
        grade = physics.climb_angle(route.mean_grade_between(grid[:-1], grid[1:]))
        force = model.resisting_force(speed, grade, middle)
        car = model.car
        drive = np.maximum(force, 0.0)
        regen = np.minimum(np.maximum(-force, 0.0), car.max_regen_force_n if car.regen_efficiency > 0 else 0.0)
        ds = np.diff(grid)
        self.grid = grid
        self.speed = speed
        self.time = np.r_[0.0, np.cumsum(ds / speed)]
        self.traction = np.r_[0.0, np.cumsum(np.asarray(model.traction_energy_rate(drive, regen)) * ds)]
        self.launch_j = np.asarray(0.5 * model.effective_mass * speed**2 / car.drive_efficiency)

    def time_at(self, s):
        """Cruise time from the start to distance ``s`` [s], without stops."""
        return np.interp(s, self.grid, self.time)

    def position_after(self, s0: float, seconds: float) -> float:
        """Where the cruise is ``seconds`` [s] after leaving ``s0`` [m], without stops [m]."""
        return float(np.interp(self.time_at(s0) + seconds, self.time, self.grid))

    def launch_energy_j(self, s0: float) -> float:
        """Kinetic energy drawn to reach cruise from rest at ``s0`` [J]."""
        index = min(np.searchsorted(self.grid, s0, side="right") - 1, self.speed.size - 1)
        return float(self.launch_j[max(index, 0)])


def _drive_cruise(ctx: _Race, track: _CruiseTrack, s0, s1, t0, energy):
    """Drive the cruise from ``s0`` to ``s1`` leaving at ``t0`` with ``energy``.

    Returns (arrival time [s], arrival energy [J], lowest energy on the way [J]).
    """
    inner = track.grid[(track.grid > s0) & (track.grid < s1)]
    s = np.r_[s0, inner, s1]
    t = t0 + track.time_at(s) - track.time_at(s0)
    traction = np.interp(s, track.grid, track.traction)
    sun = np.asarray(ctx.model.solar_model.power_w(s, t), dtype=float) * np.ones_like(s)
    bus = ctx.model.car.aux_power_w - sun
    steps = -np.diff(traction) - 0.5 * (bus[1:] + bus[:-1]) * np.diff(t)
    level = energy - track.launch_energy_j(s0)
    lowest = level
    for step in steps:
        level = min(level + step, ctx.max_energy_j)
        lowest = min(lowest, level)
    return float(t[-1]), level, lowest


def simulate_cruise(ctx: _Race, cruise_mps: float) -> CruiseRun:
    """Race at one cruise speed (under the limits), stopping where the rules say.

    Parameters
    ----------
    ctx : the race
    cruise_mps : wished speed [m s^-1]

    Returns
    -------
    :class:`CruiseRun`
    """
    track = _CruiseTrack(ctx, cruise_mps)
    clock, charges, stops = ctx.clock, ctx.charges, ctx.stops
    length = ctx.length_m
    day = clock.first_day
    position, time, energy = 0.0, clock.departure_s(day), ctx.initial_energy_j
    lowest = energy - ctx.min_energy_j
    ordering, nights = [], {}
    next_stop = 0
    while True:
        close = clock.close_s(day)
        target = stops[next_stop].distance_m if next_stop < len(stops) else length
        arrival = time + track.time_at(target) - track.time_at(position)
        if arrival <= close:
            time, energy, low = _drive_cruise(ctx, track, position, target, time, energy)
            lowest = min(lowest, low - ctx.min_energy_j)
            position = target
            if next_stop >= len(stops):
                lowest = min(lowest, energy - ctx.final_min_energy_j)
                return CruiseRun(cruise_mps, tuple(ordering), nights, lowest, time)
            stop = stops[next_stop]
            if time + stop.duration_s <= close:
                ordering.append(Event("stop", day, next_stop))
                energy = min(energy + charges.energy_j(stop.distance_m, time, time + stop.duration_s), ctx.max_energy_j)
                time += stop.duration_s
            else:
                ordering.append(Event("night_at_stop", day, next_stop))
                energy = min(energy + charges.split_energy_j(next_stop, day, time), ctx.max_energy_j)
                time = clock.open_s(day + 1) + time + stop.duration_s - close
                day += 1
            next_stop += 1
        else:
            end = track.position_after(position, close - time)
            _, energy, low = _drive_cruise(ctx, track, position, end, time, energy)
            lowest = min(lowest, low - ctx.min_energy_j)
            ordering.append(Event("night", day))
            nights[day] = end
            energy = min(energy + charges.night_energy_j(day, end), ctx.max_energy_j)
            position, day = end, day + 1
            time = clock.open_s(day)
        if day - clock.first_day >= MAX_DAYS:
            return CruiseRun(cruise_mps, tuple(ordering), nights, -math.inf, math.inf)


def fastest_cruise(ctx: _Race) -> CruiseRun:
    """The fastest cruise whose battery never runs short.

    Speeds from the race maximum down by steps of 20 % until one is feasible, then a
    bisection between it and the last infeasible one.

    Raises
    ------
    InfeasibleError : when no cruise down to a few km/h finishes with the battery above
        its floor within ``MAX_DAYS`` days
    """
    high = float(ctx.scenario.race.max_speed_kph) * KPH
    best = simulate_cruise(ctx, high)
    if best.lowest_margin_j >= 0.0:
        return best
    low = high
    for _ in range(16):
        low *= 0.8
        best = simulate_cruise(ctx, low)
        if best.lowest_margin_j >= 0.0:
            break
        high = low
    else:
        finite = math.isfinite(best.lowest_margin_j)
        short = f"runs {-best.lowest_margin_j / J_PER_WH:.0f} Wh short" if finite else f"takes more than {MAX_DAYS} days"
        raise InfeasibleError(
            f"the battery and the sun cannot finish this race within the driving windows: even a cruise at "
            f"{low * 3.6:.0f} km/h {short}.",
            shortfall_wh=-best.lowest_margin_j / J_PER_WH if finite else None,
        )
    while high - low > 0.02:
        middle = 0.5 * (low + high)
        candidate = simulate_cruise(ctx, middle)
        if candidate.lowest_margin_j >= 0.0:
            low, best = middle, candidate
        else:
            high = middle
    return best


# ======================================================================================
# Phases
# ======================================================================================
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
        """True when an end of the phase is a day's end, a decision variable."""
        return "night" in (self.start.kind, self.end.kind)


def _position(ctx: _Race, event: Event, nights: dict) -> float:
    """Distance of an event [m]: fixed, or the current value of a day end."""
    if event.kind == "start":
        return 0.0
    if event.kind == "finish":
        return ctx.length_m
    if event.kind == "night":
        return float(nights[event.day])
    return ctx.stops[event.stop].distance_m


def _phases(ctx: _Race, ordering, nights: dict) -> list[Phase]:
    """The phases of an ordering, with their ``tau`` grids from the current positions."""
    day = ctx.clock.first_day
    events = [Event("start", day)] + list(ordering)
    last_day = day + sum(1 for e in ordering if e.kind != "stop")
    events.append(Event("finish", last_day))
    phases = []
    for a, b in zip(events[:-1], events[1:]):
        s0, s1 = _position(ctx, a, nights), _position(ctx, b, nights)
        length = max(s1 - s0, MIN_PHASE_M)
        breaks = []
        if a.kind != "night" and b.kind != "night":
            breaks = [c - s0 for c in ctx.route.speed_limit_changes() if s0 < c < s1]
        if b.kind != "finish" or isinstance(ctx.final_speed, float):
            # The car coasts to rest before an event: a finer step resolves the coast.
            fine = min(END_STEP_M, ctx.step_m)
            zone = min(END_ZONE_M, length)
            breaks += list(length - np.arange(fine, zone, fine))
        nodes = mesh_module.build_mesh(length, ctx.step_m, breaks, [0.0, length])
        phases.append(Phase(a, b, day, nodes / nodes[-1]))
        if b.kind in ("night", "night_at_stop"):
            day += 1
    return phases


def _phase_boundary(ctx: _Race, phase: Phase, first: bool, last: bool) -> Boundary:
    """Speeds and energy bounds of a phase (start time and energy filled by the caller)."""
    initial = ctx.initial_speed_mps if first else 0.0
    final = ctx.final_speed if last else 0.0
    if last and ctx.final_speed == "initial" and not first:
        final = None
    return Boundary(
        initial_speed_mps=initial,
        final_speed=final,
        start_time_s=0.0,
        initial_energy_j=ctx.initial_energy_j,
        min_energy_j=ctx.min_energy_j,
        max_energy_j=ctx.max_energy_j,
        final_min_energy_j=ctx.final_min_energy_j if last else ctx.min_energy_j,
    )


def _close_of(ctx: _Race, phase: Phase) -> float:
    return ctx.clock.close_s(phase.day)


def _link_time(ctx: _Race, event: Event, arrival_s):
    """Departure time after an event, from the arrival time [s] (numbers or CasADi)."""
    clock = ctx.clock
    if event.kind == "stop":
        return arrival_s + ctx.stops[event.stop].duration_s
    if event.kind == "night":
        return clock.open_s(event.day + 1) + 0.0 * arrival_s
    duration = ctx.stops[event.stop].duration_s
    return clock.open_s(event.day + 1) + arrival_s + duration - clock.close_s(event.day)


def _link_charge(ctx: _Race, event: Event, arrival_s, position_m, guessing: bool = False):
    """Charge available at an event [J], from the arrival time and the position.

    ``guessing`` (numeric position of a first guess) lets a night's table be laid around it.
    """
    if event.kind == "stop":
        return ctx.charges.stop(event.stop, event.day)(arrival_s)
    if event.kind == "night":
        return ctx.charges.night(event.day, position_m if guessing else None)(position_m)
    return ctx.charges.split(event.stop, event.day)(arrival_s)


# ======================================================================================
# First guesses
# ======================================================================================
@dataclass
class _PhaseGuess:
    nodes_m: np.ndarray
    values: dict


def _guess_phase(ctx: _Race, phase: Phase, first: bool, last: bool, s0: float, s1: float, time: float, energy: float, speed_at):
    """One phase driven at the wished speed under its envelope: (nodes, values)."""
    nodes = s0 + phase.tau * max(s1 - s0, MIN_PHASE_M)
    stretch = _stretch(ctx, nodes)
    boundary = _phase_boundary(ctx, phase, first, last)
    boundary.start_time_s, boundary.initial_energy_j = time, energy
    envelope = speed_envelope(ctx.model, stretch, boundary)
    wished = np.maximum(np.asarray(speed_at(nodes), dtype=float), CREEP_SPEED)
    speed = limited_profile(envelope, wished, boundary, boundary_ramps(ctx.model, stretch, boundary))
    run = resimulate(
        ctx.model,
        nodes,
        speed,
        grade_rad_at=lambda s: np.interp(s, stretch.distance_m, stretch.grade_rad),
        heading_deg_at=None,
        start_time_s=time,
        initial_energy_j=energy,
        substeps=1,
    )
    clock = run.time_s[run.node_index]
    stored = np.clip(run.energy_j[run.node_index], ctx.min_energy_j, ctx.max_energy_j)
    values = {"speed": speed, "time": clock, "energy": stored}
    values.update(interval_controls(ctx.model, stretch, speed, clock))
    return nodes, values


def _guess(ctx: _Race, phases, nights: dict, speed_at) -> list[_PhaseGuess]:
    """Per-phase guesses: the wished speed under each phase's envelope, re-simulated and chained.

    A day's end is moved (in ``nights``, in place) to where the guess's clock reaches the
    window's end, so the guess meets its clock.

    Parameters
    ----------
    speed_at : callable distance [m] -> wished speed [m s^-1]
    """
    guesses = []
    time, energy = ctx.clock.departure_s(ctx.clock.first_day), ctx.initial_energy_j
    for index, phase in enumerate(phases):
        first, last = index == 0, index == len(phases) - 1
        s0, s1 = _position(ctx, phase.start, nights), _position(ctx, phase.end, nights)
        close = _close_of(ctx, phase)
        for _ in range(4):
            nodes, values = _guess_phase(ctx, phase, first, last, s0, s1, time, energy, speed_at)
            took = float(values["time"][-1]) - time
            if phase.end.kind != "night" or abs(float(values["time"][-1]) - close) < 1.0 or took <= 0.0:
                break
            low, high = ctx.charges.night_range(phase.end.day, default=(0.0, ctx.length_m))
            s1 = float(np.clip(s0 + (s1 - s0) * (close - time) / took, max(s0 + MIN_PHASE_M, low), high))
            nights[phase.end.day] = s1
        if math.isfinite(close):
            values["time"] = np.minimum(values["time"], close)
        guesses.append(_PhaseGuess(nodes, values))
        arrival = float(values["time"][-1])
        if phase.end.kind == "night_at_stop":
            duration = ctx.stops[phase.end.stop].duration_s
            arrival = min(max(arrival, close - duration), close)
        if phase.end.kind != "finish":
            charge = float(_link_charge(ctx, phase.end, arrival, s1, guessing=True))
            time = float(_link_time(ctx, phase.end, arrival))
            energy = min(float(values["energy"][-1]) + charge, ctx.max_energy_j)
    return guesses


# ======================================================================================
# The NLP
# ======================================================================================
@dataclass
class _Transcribed:
    program: object
    nlp: dict
    bounds: dict
    time_offsets: list
    phases: list
    nights: list


def _transcribe(ctx: _Race, phases, guesses, night_guess: dict, scales: Scales, objective_scale_s: float) -> _Transcribed:
    """All phases, their links and the arrival-time objective as one NLP."""
    model, car = ctx.model, ctx.model.car
    program = new_program()
    nights = {}
    for day in sorted(night_guess):
        ctx.charges.night(day, night_guess[day])
        low, high = ctx.charges.night_range(day)
        nights[day] = program.variable(f"night_{day}", 1, POSITION_SCALE_M, low, high, night_guess[day])

    def position(event):
        return nights[event.day] if event.kind == "night" else _position(ctx, event, {})

    row = lambda x: ca.reshape(x, 1, x.numel())
    with_heading = not model.calm
    force_bounds = (car.max_drive_force_n, car.max_regen_force_n if car.regen_efficiency > 0 else 0.0, car.max_brake_force_n)
    inputs = ("states_a", "states_b", "controls", "route_a", "route_b", "environment_a", "environment_b")
    pieces = {name: [] for name in inputs}
    ends, offsets, node_rows, time_rows = [], [], [], []
    for index, (phase, guess) in enumerate(zip(phases, guesses)):
        first, last = index == 0, index == len(phases) - 1
        n = phase.tau.size
        s0, s1 = position(phase.start), position(phase.end)
        if phase.movable:
            nodes = s0 + ca.DM(phase.tau).T * (s1 - s0)
            program.constrain(s1 - s0, POSITION_SCALE_M, MIN_PHASE_M, np.inf)
        else:
            nodes = ca.DM(s0 + phase.tau * (s1 - s0)).T
        limit = _speed_limits(ctx, guess.nodes_m)
        low = np.minimum(np.full(n, CREEP_SPEED), limit)
        high = limit.copy()
        boundary = _phase_boundary(ctx, phase, first, last)
        if boundary.initial_speed_mps is not None:
            low[0] = high[0] = min(boundary.initial_speed_mps, limit[0])
        else:
            low[0] = 0.0
        if isinstance(boundary.final_speed, float):
            low[-1] = high[-1] = min(boundary.final_speed, limit[-1])
        v = program.variable(f"speed_{index}", n, scales.speed_mps, low, high, guess.values["speed"])
        e_low = np.full(n, ctx.min_energy_j)
        e_high = np.full(n, ctx.max_energy_j)
        if first:
            e_low[0] = e_high[0] = ctx.initial_energy_j
        if last:
            e_low[-1] = max(ctx.min_energy_j, ctx.final_min_energy_j)
        energy = program.variable(f"energy_{index}", n, scales.energy_j, e_low, e_high, guess.values["energy"])
        # Clock: an offset (the guessed departure) plus a scaled variable, so its raw value is O(1).
        offset = float(guess.values["time"][0])
        duration = max(float(guess.values["time"][-1] - guess.values["time"][0]), 60.0)
        open_s = ctx.clock.departure_s(phase.day) if phase.day == ctx.clock.first_day else ctx.clock.open_s(phase.day)
        close = _close_of(ctx, phase)
        t_low = np.full(n, open_s - offset)
        t_high = np.full(n, (close if math.isfinite(close) else np.inf) - offset)
        if first:
            t_low[0] = t_high[0] = ctx.clock.departure_s(phase.day) - offset
        if phase.start.kind == "night":
            t_low[0] = t_high[0] = ctx.clock.open_s(phase.day) - offset
        if phase.end.kind == "night":
            t_low[-1] = close - offset
        elif phase.end.kind == "night_at_stop":
            t_low[-1] = close - ctx.stops[phase.end.stop].duration_s - offset
        elif phase.end.kind == "stop" and math.isfinite(close):
            t_high[-1] = close - ctx.stops[phase.end.stop].duration_s - offset
        clock = offset + program.variable(f"time_{index}", n, duration, t_low, t_high, guess.values["time"] - offset)
        offsets.append(offset)
        drive, regen, brake = (
            program.variable(f"{name}_{index}", n - 1, scales.force_n, 0.0, bound, guess.values[name])
            for name, bound in zip(("drive", "regen", "brake"), force_bounds)
        )
        # Gravity from each interval's elevation change, given as the grade of both its
        # ends (the interval function takes the mean of the two).
        grade = ctx.splines.interval_grade_rad(nodes if phase.movable else np.asarray(nodes).ravel())
        grade = grade if phase.movable else ca.DM(grade).T
        heading = ctx.splines.heading_deg(nodes) if with_heading else ca.DM.zeros(1, n)
        if with_heading and not phase.movable:
            heading = ca.DM(ctx.splines.heading_deg(np.asarray(nodes).ravel())).T
        pieces["route_a"].append(ca.vertcat(nodes[:, :-1], grade, heading[:, :-1]))
        pieces["route_b"].append(ca.vertcat(nodes[:, 1:], grade, heading[:, 1:]))
        node_rows.append(nodes)
        time_rows.append(row(clock))
        pieces["states_a"].append(ca.vertcat(row(v[:-1]), row(energy[:-1]), row(clock[:-1])))
        pieces["states_b"].append(ca.vertcat(row(v[1:]), row(energy[1:]), row(clock[1:])))
        pieces["controls"].append(ca.vertcat(row(drive), row(regen), row(brake)))
        ends.append({"v0": v[0], "v1": v[-1], "e0": energy[0], "e1": energy[-1], "t0": clock[0], "t1": clock[-1], "s1": s1})
    # The sun and the wind at every node of every phase, one vectorised call each (their
    # splines are call nodes, as in planner.transcription).
    every_node, every_time = ca.horzcat(*node_rows), ca.horzcat(*time_rows)
    bus = row(model.bus_power(every_node, every_time) + 0.0 * every_time)
    if model.calm:
        wind = ca.DM.zeros(2, every_time.numel())
    else:
        east, north = model.wind_model.velocity(every_node, every_time)
        wind = ca.vertcat(row(east + 0.0 * every_time), row(north + 0.0 * every_time))
    environment = ca.vertcat(bus, wind)
    first_nodes = np.cumsum([0] + [p.tau.size for p in phases[:-1]])
    left = np.concatenate([o + np.arange(p.tau.size - 1) for o, p in zip(first_nodes, phases)]).tolist()
    pieces["environment_a"] = [environment[:, left]]
    pieces["environment_b"] = [environment[:, [i + 1 for i in left]]]
    interval = trapezoidal_interval_function(model, scales, with_heading)
    total = sum(p.tau.size - 1 for p in phases)
    arguments = [ca.horzcat(*pieces[name]) for name in inputs]
    defects, power, overlap = interval.map(total)(*arguments)
    program.constrain(ca.vec(defects), 1.0)
    if np.isfinite(car.max_drive_power_w):
        program.constrain(ca.vec(power), car.max_drive_power_w, -np.inf, car.max_drive_power_w)
    # ---- links ----------------------------------------------------------------------
    for phase, before, after in zip(phases[:-1], ends[:-1], ends[1:]):
        event = phase.end
        departure = _link_time(ctx, event, before["t1"])
        if event.kind != "night":
            program.constrain(after["t0"] - departure, 60.0)
        charge = _link_charge(ctx, event, before["t1"], before["s1"])
        program.constrain(after["e0"] - before["e1"] - charge, scales.energy_j, -np.inf, 0.0)
    if ctx.final_speed == "initial" and len(phases) > 1:
        program.constrain(ends[-1]["v1"] - ends[0]["v0"], scales.speed_mps)
    # ---- objective ------------------------------------------------------------------
    overlap_scale = scales.typical_force_n**2 * ctx.length_m
    objective = ends[-1]["t1"] / objective_scale_s + OVERLAP_PENALTY * ca.sum2(overlap) / overlap_scale
    nlp, bounds = program.nlp(objective)
    return _Transcribed(program, nlp, bounds, offsets, phases, sorted(night_guess))


def _pack_guess(problem: _Transcribed, guesses, night_guess: dict) -> np.ndarray:
    values = {f"night_{day}": s for day, s in night_guess.items()}
    for index, (guess, offset) in enumerate(zip(guesses, problem.time_offsets)):
        for name, array in guess.values.items():
            values[f"{name}_{index}"] = array - offset if name == "time" else array
    return problem.program.pack(values)


# ======================================================================================
# One solve of one ordering
# ======================================================================================
@dataclass
class _Solution:
    ordering: tuple
    phases: list
    nights: dict
    phase_values: list
    phase_nodes: list
    arrival_s: float
    iterations: int
    status: str
    seconds: float


def _ipopt(quiet: bool, scenario) -> dict:
    from .solver import _ipopt_options

    options = _ipopt_options(quiet, scenario.solver.max_iterations, scenario.solver.tolerance)
    # The first guess meets its clock: each day ends at the window's close, on its bound.
    # IPOPT's default push of 1 % of a variable's scale off its bounds would move those
    # clocks by minutes and break the guess; push by a tiny amount instead.
    options.update({"ipopt.bound_push": BOUND_PUSH, "ipopt.bound_frac": BOUND_PUSH})
    return options


def _solve_ordering(ctx: _Race, ordering, nights: dict, speed_at, phases=None) -> _Solution | None:
    """Transcribe and solve one ordering from a guess; None when IPOPT fails."""
    from .solver import _describe_status

    clock = _time.perf_counter()
    nights = dict(nights)
    phases = phases if phases is not None else _phases(ctx, ordering, nights)
    guesses = _guess(ctx, phases, nights, speed_at)
    driving = sum(float(g.values["time"][-1] - g.values["time"][0]) for g in guesses)
    typical = float(np.clip(np.median(np.concatenate([g.values["speed"] for g in guesses])), 5.0, 40.0))
    scales = Scales(
        speed_mps=typical,
        energy_j=max(ctx.max_energy_j, 1.0),
        time_s=max(driving, 1.0),
        force_n=max(ctx.model.car.max_drive_force_n, 1.0),
        typical_force_n=max(float(ctx.model.resisting_force(typical, 0.0)), 1.0),
    )
    problem = _transcribe(ctx, phases, guesses, nights, scales, max(driving, 1.0))
    solver = ca.nlpsol("multiday", "ipopt", problem.nlp, _ipopt(ctx.quiet, ctx.scenario))
    bounds = dict(problem.bounds)
    bounds["x0"] = _pack_guess(problem, guesses, nights)
    result = solver(**bounds)
    stats = solver.stats()
    status = stats.get("return_status", "unknown")
    seconds = _time.perf_counter() - clock
    if not (stats.get("success") or status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")):
        count = int(stats.get("iter_count", 0))
        return _Solution(tuple(ordering), phases, nights, [], [], math.inf, count, _describe_status(status), seconds)
    values = problem.program.unpack(result["x"])
    solved_nights = {day: float(values[f"night_{day}"][0]) for day in problem.nights}
    phase_values, phase_nodes = [], []
    for index, (phase, offset) in enumerate(zip(phases, problem.time_offsets)):
        s0, s1 = _position(ctx, phase.start, solved_nights), _position(ctx, phase.end, solved_nights)
        phase_nodes.append(s0 + phase.tau * (s1 - s0))
        phase_values.append(
            {
                "speed": values[f"speed_{index}"],
                "energy": values[f"energy_{index}"],
                "time": values[f"time_{index}"] + offset,
                "drive": values[f"drive_{index}"],
                "regen": values[f"regen_{index}"],
                "brake": values[f"brake_{index}"],
            }
        )
    arrival = float(phase_values[-1]["time"][-1])
    return _Solution(
        tuple(ordering), phases, solved_nights, phase_values, phase_nodes, arrival,
        int(stats.get("iter_count", 0)), _describe_status(status), seconds,
    )


# ======================================================================================
# Changing the ordering
# ======================================================================================
def _next_ordering(ctx: _Race, solution: _Solution):
    """The ordering the solution presses towards, with the day-end guesses; None when stable.

    Returns
    -------
    (ordering, nights, reason) or None
    """
    ordering = list(solution.ordering)
    nights = dict(solution.nights)
    phases = solution.phases
    for index, phase in enumerate(phases):
        nodes = solution.phase_nodes[index]
        length = float(nodes[-1] - nodes[0])
        if phase.movable and length <= MIN_PHASE_M + PRESSED_M:
            a, b = phase.start, phase.end
            if a.kind == "stop" and b.kind == "night":
                position = ordering.index(a)
                ordering[position : position + 2] = [Event("night_at_stop", b.day, a.stop)]
                nights.pop(b.day)
                return tuple(ordering), nights, f"day {b.day} ends at {ctx.stops[a.stop].name}"
            if a.kind == "night" and b.kind == "stop":
                position = ordering.index(a)
                ordering[position : position + 2] = [Event("night_at_stop", a.day, b.stop)]
                nights.pop(a.day)
                return tuple(ordering), nights, f"day {a.day} ends at {ctx.stops[b.stop].name}"
            if a.kind == "night" and b.kind == "finish":
                ordering.remove(a)
                nights.pop(a.day)
                return tuple(ordering), nights, f"the race finishes on day {a.day}"
    for index, phase in enumerate(phases[:-1]):
        event = phase.end
        if event.kind != "night_at_stop":
            continue
        arrival = float(solution.phase_values[index]["time"][-1])
        close = ctx.clock.close_s(event.day)
        stop = ctx.stops[event.stop]
        position = ordering.index(event)
        if arrival <= close - stop.duration_s + PRESSED_S:
            # The stop fits in the day: serve it, then drive on until the window closes.
            following = _position(ctx, phases[index + 1].end, nights)
            night = min(stop.distance_m + 4.0 * MIN_PHASE_M, 0.5 * (stop.distance_m + following))
            ordering[position : position + 1] = [Event("stop", event.day, event.stop), Event("night", event.day)]
            nights[event.day] = night
            return tuple(ordering), nights, f"{stop.name} fits in day {event.day}"
        if arrival >= close - PRESSED_S:
            previous = _position(ctx, phase.start, nights)
            night = max(stop.distance_m - 4.0 * MIN_PHASE_M, 0.5 * (stop.distance_m + previous))
            ordering[position : position + 1] = [Event("night", event.day), Event("stop", event.day + 1, event.stop)]
            nights[event.day] = night
            return tuple(ordering), nights, f"{stop.name} moves to day {event.day + 1}"
    return None


def _stale_mesh(ctx: _Race, solution: _Solution) -> str | None:
    """Why the nodes of a movable phase no longer fit its solved length or limits, or None."""
    for phase, nodes, values in zip(solution.phases, solution.phase_nodes, solution.phase_values):
        if not phase.movable:
            continue
        if np.max(np.diff(nodes)) > 1.5 * ctx.step_m:
            return "day end moved far: mesh laid anew"
        if np.any(values["speed"] > _speed_limits(ctx, nodes) + 1e-6):
            return "day end moved across a speed-limit change: limits laid anew"
    return None


def _speed_function(solution: _Solution):
    """The solution's speed as a function of distance, for the next guess [m s^-1]."""
    distance = np.concatenate(solution.phase_nodes)
    speed = np.concatenate([v["speed"] for v in solution.phase_values])
    keep = np.r_[np.diff(distance) > 0.0, True]
    distance, speed = distance[keep], speed[keep]
    cruise = float(np.median(speed))
    return lambda s: np.maximum(np.interp(s, distance, speed), 0.5 * cruise)


# ======================================================================================
# The plan
# ======================================================================================
@dataclass
class MultiDayPlan(Plan):
    """A :class:`planner.plan.Plan` of a race in days, with the local clock per node.

    Attributes
    ----------
    clock_local_h : local clock at each node, hours after midnight [h], or None
    """

    clock_local_h: np.ndarray | None = None

    PROFILE_COLUMNS = Plan.PROFILE_COLUMNS + (("clock_local_h", "clock_local_h", "{:.5f}"),)

    def profile_columns(self) -> dict[str, np.ndarray]:
        """The columns of ``profile.csv``; ``clock_local_h`` [h] and ``day`` [-] last."""
        columns = super().profile_columns()
        if columns.get("clock_local_h") is None:
            columns.pop("clock_local_h", None)
        return columns


def _phase_plans(ctx: _Race, solution: _Solution) -> list[Plan]:
    from .solver import build_plan

    plans = []
    for nodes, values in zip(solution.phase_nodes, solution.phase_values):
        plans.append(build_plan(ctx.model, _stretch(ctx, nodes), values, ctx.capacity_j, ctx.scenario))
    return plans


@dataclass
class PhaseCheck:
    """The re-simulation of every phase, each from its own start, against the plan.

    Attributes
    ----------
    phases : per phase: time and energy deviation [s], [Wh], throughput [Wh], and the
        deviations relative to the phase's own driving time and throughput [-]
    time_error : sum of the phases' absolute time deviations over the driving time [-]
    energy_error : sum of the phases' absolute energy deviations over the race's energy
        throughput [-]
    contributions : each phase's share of ``time_error + energy_error`` [-]
    lowest_energy_j : least battery energy anywhere in the re-simulations [J]
    throughput_j : energy throughput of the race [J]
    """

    phases: list
    time_error: float
    energy_error: float
    contributions: np.ndarray
    lowest_energy_j: float
    throughput_j: float


def check_phases(ctx: _Race, plans) -> PhaseCheck:
    """Re-simulate each phase from its own start state (:func:`planner.solver.resimulate_plan`).

    The events reset nothing the re-simulation could get wrong (the clock jumps and the
    charge are exact), so the race's deviation is the sum of its phases': that sum, over
    the driving time and over the energy throughput, is what the tolerance applies to, as
    it does to a one-stretch race.
    """
    from .solver import resimulate_plan

    runs = [resimulate_plan(ctx.model, plan, ctx.route) for plan in plans]
    driving = max(sum(plan.total_time_s for plan in plans), 1e-9)
    throughput = max(sum(run.throughput_j for run in runs), 1e-9)
    rows, shares = [], []
    for index, (plan, run) in enumerate(zip(plans, runs)):
        time_gap = run.final_time_s - float(plan.time_s[-1])
        energy_gap = run.final_energy_j - float(plan.energy_j[-1])
        rows.append(
            {
                "phase": index,
                "start_distance_m": float(plan.distance_m[0]),
                "end_distance_m": float(plan.distance_m[-1]),
                "time_deviation_s": time_gap,
                "energy_deviation_wh": energy_gap / J_PER_WH,
                "energy_throughput_wh": run.throughput_j / J_PER_WH,
                "phase_time_error": abs(time_gap) / max(plan.total_time_s, 1e-9),
                "phase_energy_error": abs(energy_gap) / max(run.throughput_j, 1e-9),
                "min_resimulated_soc": float(np.min(run.energy_j) / plan.capacity_j),
            }
        )
        shares.append(abs(time_gap) / driving + abs(energy_gap) / throughput)
    shares = np.asarray(shares)
    return PhaseCheck(
        phases=rows,
        time_error=sum(abs(r["time_deviation_s"]) for r in rows) / driving,
        energy_error=sum(abs(r["energy_deviation_wh"]) for r in rows) * J_PER_WH / throughput,
        contributions=shares / max(float(np.sum(shares)), 1e-300),
        lowest_energy_j=min(float(np.min(run.energy_j)) for run in runs),
        throughput_j=throughput,
    )


def _refuse_broken_limits(ctx: _Race, plans, check: PhaseCheck) -> None:
    """Raise SolverFailure when the plan breaks the tolerance or a limit of the car or battery."""
    car = ctx.model.car
    problems = []
    if check.time_error > PHASE_TOLERANCE or check.energy_error > PHASE_TOLERANCE:
        problems.append(f"re-simulation differs by {check.time_error:.2%} in time and {check.energy_error:.2%} in energy")
    speed = np.concatenate([p.speed_mps for p in plans])
    limit = np.concatenate([p.speed_limit_mps for p in plans])
    force = np.concatenate([p.drive_force_n for p in plans])
    energy = np.concatenate([p.energy_j for p in plans])
    if np.any(speed > limit + 1e-4):
        problems.append("the plan exceeds a speed limit")
    if np.any(force > car.max_drive_force_n * (1 + 1e-6) + 1e-3):
        problems.append("the plan exceeds the motor's force")
    if np.any(force * speed > car.max_drive_power_w * (1 + 1e-6) + 1e-3):
        problems.append("the plan exceeds the motor's power")
    if np.min(energy) < ctx.min_energy_j - 1e-6 * ctx.capacity_j:
        problems.append("the plan runs the battery below its floor")
    if check.lowest_energy_j < ctx.min_energy_j - PHASE_TOLERANCE * check.throughput_j:
        problems.append("driven again, the plan runs the battery below its floor between nodes")
    if problems:
        raise SolverFailure("the optimiser's plan failed its independent check: " + "; ".join(problems) + ".")


def _refined_phases(ctx: _Race, solution: _Solution, plans, check: PhaseCheck) -> list[Phase] | None:
    """Phases with the intervals of the largest re-simulation deviation halved, or None.

    Nothing is refined while the race's deviation is within half the tolerance (as in
    :func:`planner.solver.solve_stretch`); otherwise each phase carrying at least a quarter
    of it has the ``REFINED_SHARE`` of its intervals with the largest deviation halved.
    """
    from .solver import refine_nodes, resimulate_plan

    if max(check.time_error, check.energy_error) <= 0.5 * PHASE_TOLERANCE:
        return None
    phases = []
    for phase, plan, share in zip(solution.phases, plans, check.contributions):
        if share >= 0.25:
            nodes = refine_nodes(plan, resimulate_plan(ctx.model, plan, ctx.route), share=REFINED_SHARE)
            tau = (nodes - nodes[0]) / (nodes[-1] - nodes[0])
            phases.append(Phase(phase.start, phase.end, phase.day, tau))
        else:
            phases.append(phase)
    return phases


def _solar_energy_j(plan: Plan) -> float:
    """Solar energy into the bus while driving a phase, trapezoidal in time [J]."""
    return float(np.sum(0.5 * (plan.solar_power_w[1:] + plan.solar_power_w[:-1]) * np.diff(plan.time_s)))


def _day_number(ctx: _Race, day: int) -> int:
    return day - ctx.clock.first_day + 1


def _summaries(ctx: _Race, solution: _Solution, plans) -> tuple[list, list]:
    """The ``days`` and ``stops`` summary entries."""
    clock = ctx.clock
    stops, days = [], []
    phases = solution.phases
    for index, phase in enumerate(phases[:-1]):
        event = phase.end
        if event.kind == "night":
            continue
        stop = ctx.stops[event.stop]
        arrival = float(plans[index].time_s[-1])
        departure = float(plans[index + 1].time_s[0])
        collected = float(plans[index + 1].energy_j[0] - plans[index].energy_j[-1])
        available = float(_link_charge(ctx, event, arrival, stop.distance_m))
        stops.append(
            {
                "name": stop.name,
                "distance_m": stop.distance_m,
                "minutes": stop.duration_s / 60.0,
                "day": _day_number(ctx, event.day),
                "arrival_time_s": arrival,
                "departure_time_s": departure,
                "arrival_clock": clock.iso(arrival),
                "departure_clock": clock.iso(departure),
                "overnight": event.kind == "night_at_stop",
                "charge_wh": collected / J_PER_WH,
                "charge_available_wh": available / J_PER_WH,
            }
        )
    by_day: dict[int, list[int]] = {}
    for index, phase in enumerate(phases):
        by_day.setdefault(phase.day, []).append(index)
    for day, members in sorted(by_day.items()):
        first, last = members[0], members[-1]
        end_event = phases[last].end
        solar = sum(_solar_energy_j(plans[i]) for i in members)
        drawn = sum(float(plans[i].energy_j[0] - plans[i].energy_j[-1]) + _solar_energy_j(plans[i]) for i in members)
        stop_charge = sum(float(plans[i + 1].energy_j[0] - plans[i].energy_j[-1]) for i in members[:-1])
        overnight = available = 0.0
        if end_event.kind != "finish":
            overnight = float(plans[last + 1].energy_j[0] - plans[last].energy_j[-1])
            position = float(plans[last].distance_m[-1])
            available = float(_link_charge(ctx, end_event, float(plans[last].time_s[-1]), position))
        if end_event.kind == "finish":
            where = "finish"
        elif end_event.kind == "night":
            where = "roadside"
        else:
            where = ctx.stops[end_event.stop].name
        start_s, end_s = float(plans[first].time_s[0]), float(plans[last].time_s[-1])
        days.append(
            {
                "day": _day_number(ctx, day),
                "start_time_s": start_s,
                "end_time_s": end_s,
                "start_clock": clock.iso(start_s),
                "end_clock": clock.iso(end_s),
                "start_distance_m": float(plans[first].distance_m[0]),
                "end_distance_m": float(plans[last].distance_m[-1]),
                "driving_time_s": sum(plans[i].total_time_s for i in members),
                "stopped_at": where,
                "start_energy_wh": float(plans[first].energy_j[0]) / J_PER_WH,
                "end_energy_wh": float(plans[last].energy_j[-1]) / J_PER_WH,
                "solar_driving_wh": solar / J_PER_WH,
                "stop_charge_wh": stop_charge / J_PER_WH,
                "overnight_charge_wh": overnight / J_PER_WH,
                "overnight_charge_available_wh": available / J_PER_WH,
                "energy_in_wh": (solar + stop_charge + overnight) / J_PER_WH,
                "energy_out_wh": drawn / J_PER_WH,
            }
        )
    return days, stops


def _assemble(ctx: _Race, solution: _Solution, plans) -> MultiDayPlan:
    """One plan of all phases; an event appears twice, as arrival and departure."""
    arrays = {}
    for item in dataclasses.fields(Plan):
        # every per-node array the phases' plans all have
        values = [getattr(p, item.name) for p in plans]
        if all(isinstance(v, np.ndarray) and v.shape == p.distance_m.shape for v, p in zip(values, plans)):
            arrays[item.name] = np.concatenate([np.asarray(v, dtype=float) for v in values])
    day_index = np.concatenate(
        [np.full(p.distance_m.size, _day_number(ctx, phase.day), dtype=int) for p, phase in zip(plans, solution.phases)]
    )
    return MultiDayPlan(
        **arrays,
        capacity_j=ctx.capacity_j,
        driving_time_s=sum(p.total_time_s for p in plans),
        day_index=day_index,
        clock_local_h=ctx.clock.local_hours(arrays["time_s"]),
    )


# ======================================================================================
# Entry point
# ======================================================================================
def _horizon_s(scenario, route, clock: RaceClock) -> float:
    """An end of the race for the sun's tables [s]: the days needed at 60 km/h, plus one.

    A slower race is found by the first cruise, and the tables are then built again.
    """
    if clock.window_s is None:
        return route.length_m / 10.0 + 86400.0
    hours = (clock.window_s[1] - clock.window_s[0]) / 3600.0
    days = int(math.ceil(route.length_m / (60_000.0 * hours)))
    return clock.close_s(clock.first_day + days)


def _context(scenario, route, options, solar_model, horizon_s: float | None = None) -> _Race:
    from .solver import check_climbable, models_for
    from .wind import make_wind_model

    clock = RaceClock.from_race(scenario.race)
    if clock.window_s is not None and (clock.start is None or clock.start.utcoffset() is None):
        raise InputError("race.driving_window needs race.start with a UTC offset, such as 2023-10-22T08:30:00+09:30.")
    stops = _stops_of(scenario, route)
    if clock.window_s is not None:
        window = clock.window_s[1] - clock.window_s[0]
        for stop in stops:
            if stop.duration_s >= window:
                raise InputError(
                    f"race.control_stops: the stop '{stop.name}' lasts {stop.duration_s / 60:g} minutes, "
                    "not less than the driving window."
                )
    horizon = _horizon_s(scenario, route, clock) if horizon_s is None else horizon_s
    if solar_model is None:
        solar_model, wind_model = models_for(scenario, route, horizon)
    else:
        wind_model = make_wind_model(scenario.environment)
    model = VehicleModel(scenario, solar_model, wind_model)
    battery = scenario.battery
    capacity = battery.capacity_j
    initial, final = race_speeds(scenario.race)
    step = float(options.step_m or scenario.route.step_m)
    ctx = _Race(
        scenario=scenario,
        route=route,
        model=model,
        clock=clock,
        stops=stops,
        charges=ParkedCharge(solar_model, clock, stops, route.length_m, scenario.race.charge_while_stopped, horizon),
        splines=RouteSplines(route, with_heading=not model.calm),
        step_m=step,
        capacity_j=capacity,
        initial_energy_j=battery.initial_soc * capacity,
        min_energy_j=battery.min_soc * capacity,
        max_energy_j=battery.max_soc * capacity,
        final_min_energy_j=battery.final_soc * capacity,
        initial_speed_mps=initial,
        final_speed=final,
        quiet=options.quiet,
    )
    check_climbable(model, _stretch(ctx, np.linspace(0.0, route.length_m, max(3, int(route.length_m / 200.0)))))
    return ctx


def first_cruise(scenario, route, options=None, solar_model=None) -> CruiseRun:
    """The first guess of a race in days: its fastest cruise, simulated event by event.

    Parameters
    ----------
    scenario, route, options, solar_model : as :func:`solve_multiday`

    Returns
    -------
    :class:`CruiseRun` (speed, ordering of events, day ends, battery margin, arrival)
    """
    from .solver import SolveOptions

    return fastest_cruise(_context(scenario, route, options or SolveOptions(), solar_model))


def solve_multiday(scenario, route, options, solar_model=None) -> Plan:
    """The minimum-time plan of a race in days with control stops, as one optimisation.

    Parameters
    ----------
    scenario : :class:`planner.scenario.Scenario` with ``race.driving_window`` and/or
        ``race.control_stops``
    route : :class:`planner.route.Route`
    options : :class:`planner.solver.SolveOptions` (``quiet``, ``step_m``)
    solar_model : overrides the scenario's sun (object with ``power_w``,
        ``stationary_energy_j``)

    Returns
    -------
    :class:`MultiDayPlan` (a :class:`planner.plan.Plan`): ``time_s`` elapsed since the start
    with nights and stops, ``driving_time_s``, ``day_index`` and ``clock_local_h`` per node,
    and ``summary_extra`` with ``days``, ``stops``, ``ordering_iterations``, ``orderings``,
    ``iterations``, ``solve_time_s`` and the per-phase ``resimulation``

    Raises
    ------
    InfeasibleError : the battery and the sun cannot finish within the windows
    SolverFailure : the optimiser found no plan, or its plan failed the re-simulation
    """
    clock_start = _time.perf_counter()
    ctx = _context(scenario, route, options, solar_model)
    cruise = fastest_cruise(ctx)
    if solar_model is None and cruise.finish_s > ctx.charges.horizon_s - 3600.0:
        # The race takes longer than the sun's tables reach: build them again to cover it.
        ctx = _context(scenario, route, options, None, horizon_s=cruise.finish_s + 2 * 86400.0)
        cruise = fastest_cruise(ctx)
    ordering, nights = cruise.ordering, dict(cruise.night_m)
    speed_at = lambda s, c=cruise.speed_mps: np.full(np.shape(s), c)
    seen: dict = {}
    remeshed = None
    history, solutions, entries = [], [], []
    iterations = 0
    solution = None
    for _ in range(MAX_ORDERINGS):
        solution = _solve_ordering(ctx, ordering, nights, speed_at)
        iterations += solution.iterations
        history.append(
            {
                "ordering": describe_ordering(ordering, ctx.stops),
                "status": solution.status,
                "arrival_time_s": solution.arrival_s,
                "solve_time_s": solution.seconds,
            }
        )
        seen[ordering] = solution
        if not solution.phase_values:
            break
        solutions.append(solution)
        entries.append(history[-1])
        step = _next_ordering(ctx, solution)
        if step is None:
            stale = _stale_mesh(ctx, solution)
            if stale is None or remeshed == ordering:
                break
            # Same ordering, nodes laid anew where the day ends moved.
            history[-1]["next"] = stale
            remeshed, nights, speed_at = ordering, dict(solution.nights), _speed_function(solution)
            seen.pop(ordering)
            continue
        ordering, nights, reason = step
        history[-1]["next"] = reason
        speed_at = _speed_function(solution)
        if ordering in seen:
            # Two orderings press towards each other: the optimum lies within MIN_PHASE_M
            # of a stop, and the better of the two is kept.
            history[-1]["next"] += " (already solved: the better of the two is kept)"
            break
    if not solutions:
        raise SolverFailure(
            f"the optimiser found no multi-day plan ({history[-1]['ordering']}: {history[-1]['status']}); "
            "try a larger route.step_m or check the car's limits."
        )
    best = min(solutions, key=lambda s: s.arrival_s)
    # Stable: the last plan found asked for no other ordering, and it is the one kept.
    stable = "next" not in entries[-1] and best.ordering == solutions[-1].ordering
    plans = _phase_plans(ctx, best)
    check = check_phases(ctx, plans)
    refinements = 0
    for _ in range(MAX_REFINEMENTS):
        phases = _refined_phases(ctx, best, plans, check)
        if phases is None:
            break
        refined = _solve_ordering(ctx, best.ordering, best.nights, _speed_function(best), phases=phases)
        iterations += refined.iterations
        if not refined.phase_values:
            break
        best, plans = refined, _phase_plans(ctx, refined)
        check = check_phases(ctx, plans)
        refinements += 1
    _refuse_broken_limits(ctx, plans, check)
    plan = _assemble(ctx, best, plans)
    days, stops = _summaries(ctx, best, plans)
    plan.summary_extra.update(
        {
            "days": days,
            "stops": stops,
            "solve_time_s": _time.perf_counter() - clock_start,
            "iterations": iterations,
            "ordering_iterations": len(history),
            "ordering_stable": stable,
            "orderings": history,
            "mesh_refinements": refinements,
            "first_guess": f"cruise at {cruise.speed_mps * 3.6:.1f} km/h",
            "transcription": "trapezoidal",
            "solver_status": best.status,
            "min_soc_floor": scenario.battery.min_soc,
            "elapsed_time_s": best.arrival_s,
            "resimulation": {
                "resimulation_time_error": check.time_error,
                "resimulation_energy_error": check.energy_error,
                "energy_throughput_wh": check.throughput_j / J_PER_WH,
                "min_resimulated_soc": check.lowest_energy_j / ctx.capacity_j,
                "phases": check.phases,
            },
        }
    )
    return plan

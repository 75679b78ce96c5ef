"""The planner from Python: :class:`Race` for notebooks, :func:`solve` for one plan.

A :class:`Race` adds no physics of its own (in the spirit of pvlib's ``ModelChain``): it
holds a scenario and its route, and hands them to the one optimal-control core
(:mod:`planner.ocp`)::

    race = planner.Race.from_toml("routes/hilly_road.toml")
    plan = race.solve()
    heavier = race.with_changes({"car.mass_kg": 290}).solve()
    frame = plan.to_frame()
"""

from __future__ import annotations

import copy
import datetime as _dt
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from .environment import race_context
from .errors import InfeasibleError, InputError, SolverFailure
from .farthest import cut_scenario, farthest_by_deadline
from .loops import plan_with_loops
from .ocp.drive import SolveOptions, fastest_cruise, solve_context
from .ocp.check import check_race
from .ocp.solution import split_phases
from .ocp.guesses import CruiseRun
from .ocp.phases import RaceClock
from .limits import top_speed_bound_mps
from .plan import Plan
from .replan import (
    CarState, MidRaceStart, PreviousLayout, PreviousValues, check_state, departure, keeps_to_plan, layout_use, read_previous_plan,
    rest_of_route, rest_of_scenario, shift_plan, warm_speed_function, whole_route_model,
)
from .route import Route, load_builtin_route, load_route
from .scenario import Scenario, load_scenario, scenario_from_dict
from .timezones import solve_on_local_clock

#: Speed whose arrival time the clear sky's tables cover first [m s^-1] (36 km/h) ...
HORIZON_SPEED_MPS = 10.0
#: ... and at the most, when a plan is slower [m s^-1] (18 km/h).
SLOWEST_SPEED_MPS = 5.0
#: Driving speed whose days the sun's tables of a race in days cover first [m s^-1].
DAYS_HORIZON_SPEED_MPS = 60.0 / 3.6


def load_route_for(scenario: Scenario):
    """The scenario's route (file or built-in), cleaned as the importer does."""
    config = scenario.route
    if config.builtin:
        return load_builtin_route(config.builtin, smoothing_m=config.smoothing_m)
    return load_route(config.file, smoothing_m=config.smoothing_m)


def _horizons_s(scenario: Scenario, route, own_sun: bool, start_s: float = 0.0) -> list[float]:
    """How far the sun's tables reach, first and (if a plan is slower) then, for a race
    departing ``start_s`` after the race start [s]."""
    clock = RaceClock.from_race(scenario.race, start_s)
    if scenario.race.objective == "distance":
        return [(scenario.race.end - scenario.race.start).total_seconds() + 3600.0]
    if clock.window_s is None and not scenario.race.control_stops:
        horizons = [start_s + route.length_m / speed + 3600.0 for speed in (HORIZON_SPEED_MPS, SLOWEST_SPEED_MPS)]
        # only the clear-sky tables depend on the horizon
        return horizons if own_sun and scenario.solar.model in ("clear-sky", "weather") else horizons[-1:]
    if clock.window_s is None:
        return [start_s + route.length_m / HORIZON_SPEED_MPS + 86400.0]
    hours = (clock.window_s[1] - clock.window_s[0]) / 3600.0
    days = int(math.ceil(route.length_m / (DAYS_HORIZON_SPEED_MPS * 3600.0 * hours)))
    return [clock.close_s(clock.first_day + days)]


def circuit_laps(scenario: Scenario, lap) -> int:
    """How many laps of a circuit to lay out for a race for distance: more than the car
    could drive by the deadline at its top speed (the race's, or its own on the level) [-]."""
    car = scenario.car
    top_mps = min(scenario.race.max_speed_kph / 3.6, top_speed_bound_mps(car.max_drive_power_w, car.drag_area_m2, scenario.environment.density, car.mass_kg))
    reach_m = top_mps * (scenario.race.end - scenario.race.start).total_seconds()
    return int(math.ceil(reach_m / lap.length_m)) + 1


def solve(scenario: Scenario, route=None, options: SolveOptions | None = None, solar_model=None, wind_model=None, reporter=None) -> Plan:
    """The optimal plan of a scenario: to the finish soonest, or (``race.objective =
    "distance"``) as far as possible by ``race.end``, round a circuit where ``route.loop``.

    Parameters
    ----------
    scenario : the scenario
    route : a :class:`planner.route.Route` (one lap of a circuit); loaded from the scenario when None
    options : :class:`planner.ocp.drive.SolveOptions`
    solar_model, wind_model : override the scenario's sun and wind models
    reporter : told of each stage of the solve (:class:`planner.progress.ProgressReporter`), or None

    Returns
    -------
    :class:`planner.plan.Plan`, re-simulated and within tolerance; a circuit's summary
    has ``laps`` (and, with ``race.whole_laps``, the plan of the whole laps reached)

    Raises
    ------
    InfeasibleError
        when the race cannot be finished (with the energy missing where it is known)
    SolverFailure
        when IPOPT fails from every start tried, or its plan fails the check
    """
    options = options or SolveOptions()
    route = route if route is not None else load_route_for(scenario)
    plan = _solve_race(scenario, route, options, solar_model, wind_model, reporter)
    # a search (planner.farthest, planner.loops) leaves the race it planned on the plan
    solved = None if plan.route is None else (plan.scenario, plan.route)
    annotate_plan(plan, scenario, route, solved)
    return plan


def annotate_plan(plan: Plan, scenario: Scenario, route, solved=None) -> None:
    """Give a plan what its files show beyond the solve: the race's start (for the local
    clock), the scenario's name, and the coordinates of its nodes where the route has them
    (a circuit's lap repeats).  ``solved``: the (scenario, route) of the race a search
    planned in the scenario's place (a finish cut short, loops laid in), or None."""
    plan.race_start = scenario.race.start
    plan.summary_extra["race_start"] = None if scenario.race.start is None else scenario.race.start.isoformat()
    plan.summary_extra["scenario_file"] = None if scenario.source is None else str(scenario.source)
    plan.scenario_name = Path(scenario.source).stem if scenario.source else None
    if solved is not None:
        plan.scenario, plan.route = solved
    else:
        plan.scenario, plan.route = scenario, route
        if scenario.route.loop:
            plan.route = route.repeated(max(1, int(math.ceil(float(plan.distance_m[-1]) / route.length_m - 1e-9))))
    if plan.route.has_coordinates:
        # a circuit's laid route holds every lap; positions come from the route planned
        plan.latitude_deg, plan.longitude_deg = plan.route.position_at(np.asarray(plan.distance_m, dtype=float))


def _solve_race(scenario: Scenario, route, options: SolveOptions, solar_model=None, wind_model=None, reporter=None) -> Plan:
    """:func:`solve` on a loaded route."""
    # every race to a finish on each place's clock where race.clock = "local"
    on_route = lambda race, along: _solve_route(race, along, options, solar_model, wind_model, reporter=reporter)
    to_finish = lambda cut, cut_route: solve_on_local_clock(on_route, cut, cut_route)

    def farthest(race, along):
        if along.speed_limit_changes().size:
            # a movable finish shifts every node of its phase across the limit changes:
            # races to fixed finishes instead (planner.farthest)
            return farthest_by_deadline(race, along, to_finish)
        return to_finish(race, along)

    if scenario.race.loops:
        if scenario.route.loop:
            raise InputError(f"{scenario.source or 'scenario'}: race.loops are loops of a stage's route; "
                             "a circuit (route.loop = true) has none")
        # the race's own cap holds everywhere: no plan is faster
        return plan_with_loops(scenario, route, to_finish, farthest, scenario.race.max_speed_kph / 3.6)
    lap_m = route.length_m
    laid_out = route.repeated(circuit_laps(scenario, route)) if scenario.route.loop else route
    relaxed = farthest(scenario, laid_out) if scenario.race.objective == "distance" else to_finish(scenario, laid_out)
    if not scenario.route.loop:
        return relaxed
    distance = float(relaxed.distance_m[-1])
    relaxed.summary_extra.update({"laps": distance / lap_m, "lap_m": lap_m})
    if not scenario.race.whole_laps:
        return relaxed
    # The relaxed optimum is the farthest any plan gets by the deadline, so n + 1 laps
    # cannot be driven; n laps are driven soonest by the race to a finish n laps away.
    laps = int(math.floor(distance / lap_m + 1e-9))
    if laps < 1:
        raise InfeasibleError(
            f"not one whole lap of {lap_m / 1000:.3f} km by race.end: the farthest plan drives {distance / 1000:.3f} km."
        )
    plan = _solve_route(cut_scenario(scenario, laps * lap_m), route.repeated(laps), options, solar_model, wind_model, reporter=reporter)
    plan.summary_extra.update(
        {
            "laps": laps,
            "lap_m": lap_m,
            "relaxed_distance_m": distance,
            "whole_laps_rule": f"{laps} laps: {laps + 1} would need {(laps + 1) * lap_m / 1000:.3f} km, beyond the "
            f"farthest plan by the deadline ({distance / 1000:.3f} km); {laps} laps are driven in the soonest time",
        }
    )
    return plan


def _solve_route(scenario: Scenario, route, options: SolveOptions, solar_model=None, wind_model=None, start=None, reporter=None) -> Plan:
    """:func:`solve` on one route as given (a circuit laid out already); ``start`` as in
    :func:`race_context` (the rest of a race)."""
    environment = scenario.environment
    if (environment.wind_speed_mps or environment.wind_file or environment.weather_file) and not route.has_coordinates:
        raise InputError(
            f"{scenario.source or 'scenario'}: wind needs the car's heading, but route "
            f"{route.name or route.source} has no latitude_deg/longitude_deg."
        )
    horizons = _horizons_s(scenario, route, solar_model is None, 0.0 if start is None else start.departure_s)
    for horizon_s in horizons:
        last = horizon_s == horizons[-1]
        ctx = race_context(scenario, route, options, horizon_s, solar_model, wind_model, start)
        cruise = None
        # a previous plan that finishes a day inside the sun's tables needs no cruise to tell
        inside = start is not None and start.layout is not None and start.layout.arrival_s + 86400.0 < horizon_s - 3600.0
        if ctx.has_events and not inside:
            cruise = fastest_cruise(ctx)
            if solar_model is None and cruise.finish_s > horizon_s - 3600.0:
                # the race takes longer than the sun's tables reach: build them again
                ctx = race_context(scenario, route, options, cruise.finish_s + 2 * 86400.0, None, wind_model, start)
                cruise = None
        try:
            plan = solve_context(ctx, cruise, reporter)
        except (InfeasibleError, SolverFailure):
            if last:
                raise
            continue
        if last or plan.time_s[-1] <= horizon_s - 3600.0:
            break
    for weather in (ctx.model.solar_model, ctx.model.wind_model):
        getattr(weather, "check_plan_times", lambda time_s: None)(plan.time_s)
    solar, wind = ctx.model.given_models
    # a rest's models are the whole route's, read further along it
    plan.models = (route, solar, wind) if start is None else (start.full_route, whole_route_model(solar), whole_route_model(wind))
    return plan


def first_cruise(scenario: Scenario, route, options: SolveOptions | None = None, solar_model=None) -> CruiseRun:
    """The first guess of a race in days: its fastest cruise, simulated event by event."""
    options = options or SolveOptions()
    horizon = _horizons_s(scenario, route, solar_model is None)[0]
    return fastest_cruise(race_context(scenario, route, options, horizon, solar_model))


class Race:
    """A scenario and its route, ready to plan, change and check.

    Build one with :meth:`from_toml` or :meth:`from_dict`; every method leaves the race
    as it is (:meth:`with_changes` returns a new one).

    Parameters
    ----------
    scenario : the validated :class:`planner.scenario.Scenario`
    route : its route, loaded once (from the scenario when None)
    """

    def __init__(self, scenario: Scenario, route=None, _data: dict | None = None, _changes: dict | None = None):
        self.scenario = scenario
        self.route = route if route is not None else load_route_for(scenario)
        self._data = _data
        self._changes = dict(_changes or {})

    @classmethod
    def from_toml(cls, path, changes: dict | None = None) -> "Race":
        """The race of a scenario file, with optional ``{"car.mass_kg": 290}`` changes."""
        return cls(load_scenario(path, dict(changes or {})), _changes=changes)

    @classmethod
    def from_dict(cls, data: dict, source=None) -> "Race":
        """The race of a scenario given as a dict of sections, as TOML would give it."""
        return cls(scenario_from_dict(data, source), _data=copy.deepcopy(data))

    def with_changes(self, changes: dict) -> "Race":
        """A new race with scenario keys changed, dotted as ``--set`` takes them."""
        merged = self._changes | dict(changes)
        if self._data is None and self.scenario.source is not None:
            scenario = load_scenario(Path(self.scenario.source), merged)
            return Race(scenario, self._route_unless_changed(changes), _changes=merged)
        data = copy.deepcopy(self._data or {})
        for key, value in changes.items():
            section, _, name = key.partition(".")
            if not name:
                raise InputError(f"change {key!r}: give a dotted scenario key, such as car.mass_kg.")
            data.setdefault(section, {})[name] = value
        return Race(scenario_from_dict(data, self.scenario.source), self._route_unless_changed(changes), _data=data)

    def _route_unless_changed(self, changes: dict):
        return None if any(key.startswith("route.") for key in changes) else self.route

    def solve(self, reporter=None, **options) -> Plan:
        """The optimal plan (keyword options of :class:`planner.ocp.drive.SolveOptions`;
        ``reporter`` as :func:`solve`'s)."""
        plan = solve(self.scenario, self.route, SolveOptions(**options), reporter=reporter)
        plan.summary_extra["scenario_overrides"] = dict(self._changes)
        return plan

    def replan(self, at_km: float, soc: float, clock, speed_kph: float | None = None, previous=None, served_minutes: float | None = None, reporter=None, **options) -> Plan:
        """The optimal rest of the race from where the car is (:func:`replan`).

        Parameters
        ----------
        at_km : distance from the route's start [km]
        soc : state of charge there [-]
        clock : local time there, a datetime or ISO 8601 text with its UTC offset
        speed_kph : the car's speed [km h^-1], or None (free)
        previous : a previous :class:`planner.plan.Plan` or plan folder, to start from
        served_minutes : minutes already served at the control stop the car is at [min]
        options : keyword options of :class:`planner.ocp.drive.SolveOptions`
        """
        if isinstance(clock, str):
            clock = _dt.datetime.fromisoformat(clock)
        if isinstance(previous, Plan):
            previous = (previous.profile_columns(), previous.summary(), previous.multipliers)
        state = CarState(
            distance_m=at_km * 1000.0,
            soc=soc,
            clock=clock,
            speed_mps=None if speed_kph is None else speed_kph / 3.6,
            served_s=None if served_minutes is None else served_minutes * 60.0,
        )
        plan = replan(self.scenario, state, self.route, SolveOptions(**options), previous, reporter)
        plan.summary_extra["scenario_overrides"] = dict(self._changes)
        return plan

    def resimulate(self, plan: Plan):
        """The independent re-simulation of a plan, phase by phase, on this race's route.

        Returns
        -------
        :class:`planner.ocp.check.RaceCheck` (``time_error``, ``energy_error``, ``runs``, ...)
        """
        horizon = max(_horizons_s(self.scenario, self.route, True)[-1], float(plan.time_s[-1]) + 3600.0)
        ctx = race_context(self.scenario, self.route, SolveOptions(), horizon)
        return check_race(ctx.model, split_phases(plan), self.route, ctx.min_energy_j, ctx.max_energy_j)


def replan(scenario, state: CarState, route: Route | None = None, options=None, previous=None, reporter=None):
    """The optimal rest of a race from the car's state.

    Parameters
    ----------
    scenario : the race's :class:`planner.scenario.Scenario`
    state : :class:`CarState`, where the car is
    route : the whole route (loaded from the scenario when None)
    options : :class:`planner.ocp.drive.SolveOptions`
    previous : a previous plan's folder, or ``(profile columns, summary)`` as
        :func:`planner.replan.read_previous_plan` gives them (and, third, the plan's
        multipliers: IPOPT then starts at its duals too), or None.  Its ``profile.csv`` speeds are the
        first start; with its ``summary.json`` (the stops and nights) the rest is laid on
        its nodes from the car's place on, in its order of events, and IPOPT starts at its
        own values (:class:`planner.replan.PreviousLayout`, :class:`planner.replan.PreviousValues`); should that solve
        fail, the driver lays its own mesh and ordering (the summary's ``previous_layout``
        says which)
    reporter : told of each stage of the solve, or None

    Returns
    -------
    :class:`planner.plan.Plan` of the rest of the race: ``distance_m`` from the route's
    start, ``time_s`` from ``race.start``; its summary has ``replan`` (the state, the
    wait, the departure) and ``arrival_time_s``, ``remaining_time_s`` [s]

    Raises
    ------
    InputError : a state outside the route, the battery or the race's clock
    InfeasibleError, SolverFailure : as :func:`planner.api.solve`
    """
    options = options or SolveOptions()
    route = route if route is not None else load_route_for(scenario)
    since = check_state(scenario, route, state)
    profile = summary = duals = None
    if previous is not None:
        profile, summary, *duals = read_previous_plan(previous) if isinstance(previous, (str, Path)) else previous
        duals = duals[0] if duals else None
    dep = departure(scenario, route, state, since, summary)
    rest = rest_of_route(route, state.distance_m)
    rest_scenario = rest_of_scenario(scenario, state, dep)
    warm = layout = None
    if profile is not None:
        warm = warm_speed_function(profile, state.distance_m)
        layout = PreviousLayout.of(profile, summary, state.distance_m, dep.time_s, route.length_m)
        if layout is not None:
            midpoints = bool(summary.get("interleaved_midpoints"))
            layout.values = PreviousValues(profile, state.distance_m, scenario.battery.capacity_j, midpoints)
            if duals is not None and keeps_to_plan(profile, state.distance_m, dep.time_s, dep.energy_j, scenario.battery.capacity_j):
                layout.multipliers = duals.shifted(-state.distance_m)
    start = MidRaceStart(route, state.distance_m, dep.time_s, warm, layout)
    fallback = None
    try:
        plan = _solve_route(rest_scenario, rest, options, start=start, reporter=reporter)
    except (InfeasibleError, SolverFailure) as failure:
        if layout is None:
            raise
        # the previous plan's mesh and ordering did not serve: the driver lays its own
        fallback = str(failure)
        plan = _solve_route(rest_scenario, rest, options, start=replace(start, layout=None), reporter=reporter)
    shift_plan(plan, state.distance_m)
    annotate_plan(plan, scenario, route)
    arrival = float(plan.time_s[-1])
    plan.summary_extra.update(
        {
            "replan": {
                "from_distance_m": state.distance_m,
                "soc": state.soc,
                "clock": state.clock.isoformat(timespec="seconds"),
                "time_s": since,
                "speed_kph": None if state.speed_mps is None else state.speed_mps * 3.6,
                "stop_served": dep.stop,
                "stop_minutes_left": dep.stop_left_s / 60.0,
                "waited_s": dep.waited_s,
                "parked_charge_wh": dep.charge_j / 3600.0,
                "departure_time_s": dep.time_s,
                "departure_clock": (scenario.race.start + _dt.timedelta(seconds=dep.time_s)).isoformat(timespec="seconds"),
                "departure_soc": dep.energy_j / scenario.battery.capacity_j,
                "warm_start": previous is not None,
                "warm_multipliers": layout is not None and layout.multipliers is not None and plan.summary_extra.get("mesh_from_previous_plan", False),
                "previous_layout": layout_use(layout, plan, fallback),
            },
            "arrival_time_s": arrival,
            "remaining_time_s": arrival - since,
        }
    )
    return plan

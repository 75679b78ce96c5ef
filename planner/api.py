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
import math
from dataclasses import replace
from pathlib import Path

from .errors import InfeasibleError, InputError, SolverFailure
from .ocp.drive import SolveOptions, fastest_cruise, solve_context
from .ocp.check import check_race
from .ocp.solution import split_phases
from .ocp.guesses import CruiseRun
from .ocp.phases import RaceClock, RaceContext
from .limits import top_speed_bound_mps
from .plan import Plan
from .problem import VehicleModel
from .route import load_builtin_route, load_route
from .scenario import Scenario, load_scenario, scenario_from_dict
from .solar import make_solar_model
from .timezones import solve_on_local_clock
from .wind import make_wind_model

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


def models_for(scenario: Scenario, route, horizon_s: float):
    """The solar and wind models of a scenario on a route, the sun tabulated to ``horizon_s`` [s]."""
    solar = make_solar_model(
        scenario.solar, route, scenario.race.start, horizon_s, stationary_tilt_deg=scenario.race.stationary_tilt_deg
    )
    return solar, make_wind_model(scenario.environment, route, scenario.race.start, scenario.solar.member)


def _horizons_s(scenario: Scenario, route, own_sun: bool) -> list[float]:
    """How far the sun's tables reach, first and (if a plan is slower) then [s]."""
    clock = RaceClock.from_race(scenario.race)
    if scenario.race.objective == "distance":
        return [(scenario.race.end - scenario.race.start).total_seconds() + 3600.0]
    if clock.window_s is None and not scenario.race.control_stops:
        horizons = [route.length_m / speed + 3600.0 for speed in (HORIZON_SPEED_MPS, SLOWEST_SPEED_MPS)]
        # only the clear-sky tables depend on the horizon
        return horizons if own_sun and scenario.solar.model in ("clear-sky", "weather") else horizons[-1:]
    if clock.window_s is None:
        return [route.length_m / HORIZON_SPEED_MPS + 86400.0]
    hours = (clock.window_s[1] - clock.window_s[0]) / 3600.0
    days = int(math.ceil(route.length_m / (DAYS_HORIZON_SPEED_MPS * 3600.0 * hours)))
    return [clock.close_s(clock.first_day + days)]


def race_context(scenario: Scenario, route, options: SolveOptions, horizon_s: float, solar_model=None, wind_model=None) -> RaceContext:
    """The race's context: its models (the given ones, or the scenario's to ``horizon_s``)."""
    own_solar, own_wind = (None, None) if solar_model and wind_model else models_for(scenario, route, horizon_s)
    model = VehicleModel(scenario, solar_model or own_solar, wind_model or own_wind)
    return RaceContext.create(scenario, route, model, options.step_m or scenario.route.step_m, horizon_s, options)


def circuit_laps(scenario: Scenario, lap) -> int:
    """How many laps of a circuit to lay out for a race for distance: more than the car
    could drive by the deadline at its top speed (the race's, or its own on the level) [-]."""
    car = scenario.car
    top_mps = min(scenario.race.max_speed_kph / 3.6, top_speed_bound_mps(car.max_drive_power_w, car.drag_area_m2, scenario.environment.density, car.mass_kg))
    reach_m = top_mps * (scenario.race.end - scenario.race.start).total_seconds()
    return int(math.ceil(reach_m / lap.length_m)) + 1


def solve(scenario: Scenario, route=None, options: SolveOptions | None = None, solar_model=None, wind_model=None) -> Plan:
    """The optimal plan of a scenario: to the finish soonest, or (``race.objective =
    "distance"``) as far as possible by ``race.end``, round a circuit where ``route.loop``.

    Parameters
    ----------
    scenario : the scenario
    route : a :class:`planner.route.Route` (one lap of a circuit); loaded from the scenario when None
    options : :class:`planner.ocp.drive.SolveOptions`
    solar_model, wind_model : override the scenario's sun and wind models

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
    if scenario.race.objective == "distance" and route.speed_limit_changes().size:
        # the movable finish shifts every node of its phase: a limit change would leave its node
        raise InputError(
            f"{scenario.source or 'scenario'}: race.objective = \"distance\" is not supported yet on a route whose "
            f"speed limit changes ({route.name or route.source} has {route.speed_limit_changes().size}); "
            "use race.max_speed_kph for one limit"
        )
    if not scenario.route.loop:
        return solve_on_local_clock(_solve_route, scenario, route, options, solar_model, wind_model)
    lap_m = route.length_m
    relaxed = _solve_route(scenario, route.repeated(circuit_laps(scenario, route)), options, solar_model, wind_model)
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
    race = replace(scenario.race, objective="time", end=None, whole_laps=False)
    fixed = replace(scenario, race=race, route=replace(scenario.route, loop=False))
    plan = _solve_route(fixed, route.repeated(laps), options, solar_model, wind_model)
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


def _solve_route(scenario: Scenario, route, options: SolveOptions, solar_model=None, wind_model=None) -> Plan:
    """:func:`solve` on one route as given (a circuit laid out already)."""
    environment = scenario.environment
    if (environment.wind_speed_mps or environment.wind_file or environment.weather_file) and not route.has_coordinates:
        raise InputError(
            f"{scenario.source or 'scenario'}: wind needs the car's heading, but route "
            f"{route.name or route.source} has no latitude_deg/longitude_deg."
        )
    horizons = _horizons_s(scenario, route, solar_model is None)
    for horizon_s in horizons:
        last = horizon_s == horizons[-1]
        ctx = race_context(scenario, route, options, horizon_s, solar_model, wind_model)
        cruise = None
        if ctx.has_events:
            cruise = fastest_cruise(ctx)
            if solar_model is None and cruise.finish_s > horizon_s - 3600.0:
                # the race takes longer than the sun's tables reach: build them again
                ctx = race_context(scenario, route, options, cruise.finish_s + 2 * 86400.0, None, wind_model)
                cruise = None
        try:
            plan = solve_context(ctx, cruise)
        except (InfeasibleError, SolverFailure):
            if last:
                raise
            continue
        if last or plan.time_s[-1] <= horizon_s - 3600.0:
            break
    for weather in (ctx.model.solar_model, ctx.model.wind_model):
        getattr(weather, "check_plan_times", lambda time_s: None)(plan.time_s)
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

    def solve(self, **options) -> Plan:
        """The optimal plan (keyword options of :class:`planner.ocp.drive.SolveOptions`)."""
        return solve(self.scenario, self.route, SolveOptions(**options))

    def resimulate(self, plan: Plan):
        """The independent re-simulation of a plan, phase by phase, on this race's route.

        Returns
        -------
        :class:`planner.ocp.check.RaceCheck` (``time_error``, ``energy_error``, ``runs``, ...)
        """
        horizon = max(_horizons_s(self.scenario, self.route, True)[-1], float(plan.time_s[-1]) + 3600.0)
        ctx = race_context(self.scenario, self.route, SolveOptions(), horizon)
        return check_race(ctx.model, split_phases(plan), self.route, ctx.min_energy_j, ctx.max_energy_j)

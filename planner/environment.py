"""The race's surroundings as models, and the race's context built on them.

The sun and the wind of a scenario on a route are built in one place, for a solve, a
re-plan's whole route, a parked car's charge and the driver's sheet.
"""

from __future__ import annotations

from .ocp.phases import RaceContext
from .problem import VehicleModel
from .scenario import Scenario
from .solar import make_solar_model
from .wind import make_wind_model


def models_for(scenario: Scenario, route, horizon_s: float):
    """The solar and wind models of a scenario on a route, the sun tabulated to ``horizon_s`` [s]."""
    solar = make_solar_model(
        scenario.solar, route, scenario.race.start, horizon_s, stationary_tilt_deg=scenario.race.stationary_tilt_deg
    )
    return solar, make_wind_model(scenario.environment, route, scenario.race.start, scenario.solar.member)


def race_context(scenario: Scenario, route, options, horizon_s: float, solar_model=None, wind_model=None, start=None) -> RaceContext:
    """The race's context: its models (the given ones, or the scenario's to ``horizon_s``
    [s]) and ``options`` (a :class:`planner.ocp.drive.SolveOptions`, or None where no solve
    follows: the scenario's step then).

    ``start`` (a :class:`planner.replan.MidRaceStart`) plans the rest of a race: ``route``
    is then the rest of the route, the models are the whole route's, and the race departs
    at ``start.departure_s`` after the race start [s].
    """
    if solar_model and wind_model:
        own_solar, own_wind = None, None
    elif start is not None:
        own_solar, own_wind = start.models(scenario, horizon_s)
    else:
        own_solar, own_wind = models_for(scenario, route, horizon_s)
    model = VehicleModel(scenario, solar_model or own_solar, wind_model or own_wind)
    departure = 0.0 if start is None else start.departure_s
    step_m = (None if options is None else options.step_m) or scenario.route.step_m
    ctx = RaceContext.create(scenario, route, model, step_m, horizon_s, options, departure)
    if start is not None:
        ctx.warm_speed = start.warm_speed
        ctx.warm_layout = start.layout
    return ctx

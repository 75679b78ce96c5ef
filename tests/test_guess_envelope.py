"""The speed envelope of the first guesses (:func:`planner.guess.speed_envelope`).

Where the road load outgrows the motor (a limit above the car's top speed, a climb the
motor cannot take at the limit), the car slows towards the speed at which full drive
force and power meet the load, and never below it.  The reference speed is the root of
eq. (2.18) at zero acceleration, ``P / v = D(v) + R + W_x`` (or the force limit below
the power's base speed), found here with scipy's brentq from the chapter's formulas, not
from the planner's own tables.  Catches an envelope that collapses to the creep speed over
a long interval (the explicit step in ``v^2`` overshooting the equilibrium: a guess that
crawls where the car could cruise, and a cruise's order of events that its guess cannot
keep), and one that lets the car go faster on a climb than its motor can hold.

The hill cruise of a race in days (the first fallback order of events) is driven again
over the route's own points, at constant speed with eq. (2.18) and the descents' surplus
braked.  Catches a cruise whose cells hide the hills (its battery runs flat on them), one
needlessly slow, and a fallback that is no longer offered.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from helpers import make_scenario
from planner.guess import speed_envelope, sustainable_speeds
from planner.physics import STANDARD_GRAVITY
from planner.problem import Boundary, Stretch, VehicleModel
from planner.route import Route
from planner.solar import ConstantSolar

CAR = {"mass_kg": 300.0, "drag_area_m2": 0.15, "mu1": 0.005, "mu2_s_per_m": 0.0, "drive_efficiency": 0.95,
       "max_drive_power_w": 3000.0, "max_drive_force_n": 600.0}
DENSITY = 1.2


def held_speed_mps(grade_rad: float) -> float:
    """Speed at which the motor's force (``min(F_max, P / v)``) meets drag, rolling and gravity [m s^-1]."""
    mass_g = CAR["mass_kg"] * STANDARD_GRAVITY

    def net(v):
        push = min(CAR["max_drive_force_n"], CAR["max_drive_power_w"] / v)
        load = 0.5 * DENSITY * CAR["drag_area_m2"] * v**2 + CAR["mu1"] * mass_g * math.cos(grade_rad) + mass_g * math.sin(grade_rad)
        return push - load

    return brentq(net, 0.5, 200.0, xtol=1e-10)


def model_and_stretch(distance_m, grade_rad: float, limit_mps: float):
    scenario = make_scenario(car=CAR, environment={"air_density_kg_m3": DENSITY})
    model = VehicleModel(scenario, ConstantSolar(0.0))
    s = np.asarray(distance_m, dtype=float)
    stretch = Stretch(
        distance_m=s, grade_rad=np.full(s.size, grade_rad), speed_limit_mps=np.full(s.size, limit_mps),
        heading_deg=None, elevation_m=s * math.tan(grade_rad),
    )
    return model, stretch


FREE = Boundary(None, None, 0.0, 1e7, 0.0, 1e7, 0.0)


@pytest.mark.parametrize("grade_rad", [0.0, 0.06])
def test_the_held_speed_is_the_balance_of_the_motor_and_the_load(grade_rad):
    model, stretch = model_and_stretch([0.0, 1000.0], grade_rad, 60.0)
    expected = held_speed_mps(grade_rad)
    # the crossing interpolated between 64 speeds up to 60 m/s, on a smooth force balance
    assert sustainable_speeds(model, stretch, 60.0) == pytest.approx(np.full(2, expected), rel=2e-3)


@pytest.mark.parametrize("grade_rad", [0.0, 0.06])
def test_a_long_interval_above_the_held_speed_slows_to_it_not_to_a_crawl(grade_rad):
    expected = held_speed_mps(grade_rad)
    model, stretch = model_and_stretch([0.0, 20_000.0, 40_000.0], grade_rad, 60.0)
    envelope = speed_envelope(model, stretch, FREE)
    assert envelope[1:] == pytest.approx(np.full(2, expected), rel=2e-3)
    # the same road on 100 m nodes: the car there is within a few per cent of the held
    # speed long before 20 km, so the two meshes agree
    fine_model, fine = model_and_stretch(np.arange(0.0, 40_001.0, 100.0), grade_rad, 60.0)
    fine_envelope = speed_envelope(fine_model, fine, FREE)
    assert fine_envelope[200] == pytest.approx(envelope[1], rel=1e-2)
    assert np.all(fine_envelope >= 0.99 * expected)


def test_a_limit_the_car_can_hold_is_kept():
    model, stretch = model_and_stretch([0.0, 20_000.0, 40_000.0], 0.0, 15.0)
    assert speed_envelope(model, stretch, FREE) == pytest.approx([15.0, 15.0, 15.0])


# ---- the hill cruise of a race in days sees the hills its mesh step hides ---------------
HILL_AMPLITUDE_M, HILL_WAVELENGTH_M, HILLY_LENGTH_M = 4.0, 600.0, 20_000.0
HILLY_CAR = {"mass_kg": 300.0, "drag_area_m2": 0.12, "mu1": 0.005, "mu2_s_per_m": 0.0, "drive_efficiency": 0.9,
             "max_drive_power_w": 5000.0, "regen_efficiency": 0.0}
HILLY_SUN_W = 200.0


def short_hills_race():
    """20 km of 4 m hills every 600 m (grades to 4 %, each descent braked: no
    regeneration), a control stop half-way, a 2 km mesh step; 200 Wh from full to empty."""
    s = np.arange(0.0, HILLY_LENGTH_M + 1.0, 20.0)
    route = Route.from_arrays(s, 100.0 + HILL_AMPLITUDE_M * np.sin(2.0 * np.pi * s / HILL_WAVELENGTH_M), name="short hills")
    scenario = make_scenario(
        route={"builtin": "flat_track", "step_m": 2000.0},
        car=HILLY_CAR, environment={"air_density_kg_m3": DENSITY},
        battery={"capacity_wh": 200.0, "initial_soc": 1.0, "min_soc": 0.0, "final_soc": 0.0},
        solar={"model": "constant", "power_w": HILLY_SUN_W},
        race={"start": "2023-10-22T08:00:00+09:30", "driving_window": ["08:00", "17:00"], "initial_speed_kph": 0.0,
              "control_stops": [{"distance_km": 10.0, "minutes": 10, "name": "Half-way"}]},
    )
    return scenario, route


def cruise_lowest_energy_j(speed_mps: float, route, capacity_j: float) -> float:
    """The battery's lowest level on a cruise at ``speed_mps`` over the route's own points,
    eq. (2.18) at constant speed with the descents' surplus braked, a launch from rest at
    the start and after the stop, and the stop's 10 minutes of sun [J]."""
    mass_g = HILLY_CAR["mass_kg"] * STANDARD_GRAVITY
    s, z = np.asarray(route.distance_m), np.asarray(route.elevation_m)
    ds, dz = np.diff(s), np.diff(z)
    angle = np.arctan2(dz, ds)
    load = 0.5 * DENSITY * HILLY_CAR["drag_area_m2"] * speed_mps**2 + HILLY_CAR["mu1"] * mass_g * np.cos(angle) + mass_g * np.sin(angle)
    step = np.maximum(load, 0.0) * np.hypot(ds, dz) / HILLY_CAR["drive_efficiency"] - HILLY_SUN_W * ds / speed_mps
    launch = 0.5 * HILLY_CAR["mass_kg"] * speed_mps**2 / HILLY_CAR["drive_efficiency"]
    after_stop = np.where(s[1:] > 10_000.0, launch - HILLY_SUN_W * 600.0, 0.0)
    used = np.cumsum(step) + launch + after_stop
    return capacity_j - float(np.max(used))


def test_the_hill_cruise_of_a_race_in_days_keeps_its_battery_over_hills_shorter_than_the_step():
    from planner import SolveOptions
    from planner.environment import race_context
    from planner.ocp.guesses import HILL_CELL_M, fastest_cruise

    scenario, route = short_hills_race()
    ctx = race_context(scenario, route, SolveOptions(quiet=True), 3 * 86400.0)
    cruise = fastest_cruise(ctx, HILL_CELL_M)
    capacity_j = 200.0 * 3600.0
    # The cruise's 200 m cells see 600 m hills a little flattened: measured 5.1 % of the
    # pack short on the route's own 20 m points (cells of 50 m: 2.0 %, 20 m: +0.3 %);
    # cells of the 2 km step (the first cruise's) are 63 % short.
    assert cruise_lowest_energy_j(cruise.speed_mps, route, capacity_j) >= -0.06 * capacity_j
    # and not needlessly slow: 5 % faster would run the pack flat
    assert cruise_lowest_energy_j(1.05 * cruise.speed_mps, route, capacity_j) < 0.0


def test_the_hill_cruise_is_the_first_fallback_order_where_the_step_hides_hills():
    # (what its order gives a race is corpus case 280's: NOTES, "The first guesses' speeds
    # on coarse meshes"; too slow for the suite)
    from types import SimpleNamespace

    from planner import SolveOptions
    from planner.environment import race_context
    from planner.ocp.drive import cautious_orderings
    from planner.ocp.guesses import HILL_CELL_M, fastest_cruise

    scenario, route = short_hills_race()
    ctx = race_context(scenario, route, SolveOptions(quiet=True), 3 * 86400.0)
    first = fastest_cruise(ctx)
    hills = fastest_cruise(ctx, HILL_CELL_M)
    assert hills.speed_mps < 0.8 * first.speed_mps  # the step's cells hide the braked descents
    ordering, nights, (start,) = cautious_orderings(ctx, SimpleNamespace(cruise_mps=first.speed_mps), set())[0]
    assert ordering == hills.ordering
    assert float(start.speed_at(np.array([5000.0]))[0]) == pytest.approx(hills.speed_mps)

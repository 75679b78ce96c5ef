"""Races for distance by a deadline, and circuits (race.objective = "distance", route.loop).

Each reference is computed here, independently of the planner: a closed-form energy
balance (brentq), a forward-backward maximum-speed profile integrated in time, and the
planner's own minimum-time race read the other way round.  They would catch a free end
that does not move (distance stuck at the guess), a clock at the deadline not enforced,
an objective of the wrong sign, or laps laid end to end at the wrong place.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import planner
from helpers import assert_consistent
from planner import physics
from required_keys import with_required_keys

START, ONE_HOUR = "2024-07-20T09:00:00-05:00", "2024-07-20T10:00:00-05:00"
CAR = {"mass_kg": 300.0, "drag_area_m2": 0.12, "mu1": 0.005, "mu2_s_per_m": 0.0, "drive_efficiency": 0.95,
       "max_drive_power_w": 4000.0, "effective_mass_ratio": 1.0, "aux_power_w": 30.0}


def circuit(length_m=5000.0, points=51, limits=None) -> planner.Route:
    s = np.linspace(0.0, length_m, points)
    return planner.Route.from_arrays(s, np.full(points, 200.0), speed_limit_kph=limits(s) if limits else None, name="circuit")


def scenario(battery_wh, sun_w, end=ONE_HOUR, race=None, step_m=500.0):
    data = {
        "route": {"builtin": "flat_track", "step_m": step_m, "loop": True},
        "car": dict(CAR),
        "battery": {"capacity_wh": battery_wh, "initial_soc": 1.0, "min_soc": 0.0, "final_soc": 0.0},
        "solar": {"model": "constant", "power_w": sun_w},
        "environment": {"air_density_kg_m3": 1.2},
        "race": {"start": START, "end": end, "objective": "distance", "initial_speed_kph": "free",
                 "final_speed_kph": "initial"} | (race or {}),
    }
    return planner.scenario_from_dict(with_required_keys(data))


def test_energy_limited_circuit_drives_the_closed_form_constant_speed():
    # Flat circuit, constant sun, lossless battery, a lap (same speed at start and end):
    # the farthest plan by the deadline is a constant speed v whose energy balance
    # (F(v) v / eta + aux - sun) T = E spends the battery exactly.
    sc, lap = scenario(battery_wh=600.0, sun_w=500.0), circuit()
    plan = planner.api.solve(sc, lap, planner.SolveOptions())
    T, energy = 3600.0, 600.0 * 3600.0

    def balance(v):
        drag, rolling, _ = physics.road_load(v, 0.0, mass=300.0, drag_area=0.12, lift_area=0.0, mu1=0.005, mu2=0.0, density=1.2)
        return ((drag + rolling) * v / 0.95 + 30.0 - 500.0) * T - energy

    speed = brentq(balance, 1.0, 60.0)
    summary = plan.summary()
    print(f"\nclosed form {speed * 3.6:.3f} km/h, {speed * T / 1000:.4f} km; plan {summary['distance_m'] / 1000:.4f} km")
    assert summary["distance_m"] == pytest.approx(speed * T, rel=5e-4)
    assert summary["laps"] == pytest.approx(summary["distance_m"] / 5000.0)
    assert plan.time_s[-1] == pytest.approx(T, abs=1e-3), "the clock is at the deadline"
    assert_consistent(plan, sc, planner.Route.from_arrays(plan.distance_m[[0, -1]], [200.0, 200.0]))


def max_speed_distance(route, car, v_limit, seconds):
    """Distance [m] the fastest profile under the limits, full power and full braking
    covers in ``seconds`` from rest (forward-backward in v^2, integrated in time)."""
    s = np.linspace(0.0, route.length_m, int(route.length_m / 2.0) + 1)
    v = np.minimum(route.speed_limit_at(s) / 3.6, v_limit)
    ds = np.diff(s)
    mass = car["mass_kg"]
    load = lambda u: physics.road_load(u, 0.0, mass=mass, drag_area=car["drag_area_m2"], lift_area=0.0, mu1=car["mu1"], mu2=0.0, density=1.2)
    v[0] = 0.0
    for k in range(s.size - 1):
        drag, rolling, _ = load(v[k])
        push = min(1000.0, car["max_drive_power_w"] / max(v[k], 0.5)) - drag - rolling
        v[k + 1] = min(v[k + 1], math.sqrt(max(v[k] ** 2 + 2.0 * ds[k] * push / mass, 0.0)))
    for k in range(s.size - 2, -1, -1):
        drag, rolling, _ = load(v[k + 1])
        v[k] = min(v[k], math.sqrt(v[k + 1] ** 2 + 2.0 * ds[k] * (3000.0 + drag + rolling) / mass))
    t = np.r_[0.0, np.cumsum(2.0 * ds / np.maximum(v[1:] + v[:-1], 1e-9))]
    return float(np.interp(seconds, t, s))


def test_unlimited_energy_on_a_circuit_is_the_fastest_profile():
    # A huge battery: the farthest plan is the fastest the car can drive, full power from
    # rest up to the race's top speed (the speed envelope of the motor and the limit).
    lap = circuit()
    sc = scenario(battery_wh=1e5, sun_w=0.0, end="2024-07-20T09:20:00-05:00",
                  race={"initial_speed_kph": 0.0, "final_speed_kph": "free", "max_speed_kph": 90.0}, step_m=250.0)
    plan = planner.api.solve(sc, lap, planner.SolveOptions())
    reference = max_speed_distance(lap.repeated(planner.api.circuit_laps(sc, lap)), CAR, 90.0 / 3.6, 1200.0)
    print(f"\nfastest profile {reference / 1000:.4f} km, plan {plan.distance_m[-1] / 1000:.4f} km")
    assert plan.distance_m[-1] == pytest.approx(reference, rel=1e-3)


def test_a_race_for_distance_on_a_route_with_limit_changes_is_refused_in_one_sentence():
    limits = lambda s: np.where((s >= 1500.0) & (s < 2500.0), 40.0, 90.0)
    with pytest.raises(planner.InputError, match="not supported yet") as caught:
        planner.api.solve(scenario(battery_wh=600.0, sun_w=500.0), circuit(limits=limits), planner.SolveOptions())
    assert "\n" not in str(caught.value)


def test_a_race_for_distance_ending_when_the_race_to_the_finish_arrives_drives_the_same_plan():
    # Principle of optimality read across objectives: the soonest arrival over L is T*;
    # the farthest distance by T* is L.
    route = planner.Route.from_arrays([0.0, 30_000.0], [100.0, 100.0], name="flat 30 km")
    timed = planner.scenario_from_dict(with_required_keys({
        "route": {"builtin": "flat_track", "step_m": 500.0}, "car": dict(CAR),
        "battery": {"capacity_wh": 300.0, "initial_soc": 1.0, "final_soc": 0.0},
        "solar": {"model": "constant", "power_w": 600.0}, "environment": {"air_density_kg_m3": 1.2},
        "race": {"start": START, "initial_speed_kph": 0.0, "final_speed_kph": "free"},
    }))
    first = planner.api.solve(timed, planner.Route.from_arrays([0.0, 20_000.0], [100.0, 100.0]), planner.SolveOptions())
    arrival = first.total_time_s
    end = (timed.race.start + __import__("datetime").timedelta(seconds=arrival)).isoformat()
    far = planner.api.solve(
        planner.scenario_from_dict(with_required_keys({
            "route": {"builtin": "flat_track", "step_m": 500.0}, "car": dict(CAR),
            "battery": {"capacity_wh": 300.0, "initial_soc": 1.0, "final_soc": 0.0},
            "solar": {"model": "constant", "power_w": 600.0}, "environment": {"air_density_kg_m3": 1.2},
            "race": {"start": START, "end": end, "objective": "distance", "initial_speed_kph": 0.0, "final_speed_kph": "free"},
        })),
        route, planner.SolveOptions(),
    )
    print(f"\nsoonest over 20 km {arrival:.2f} s; farthest by then {far.distance_m[-1]:.2f} m")
    assert far.distance_m[-1] == pytest.approx(20_000.0, rel=1e-3)
    assert np.interp(10_000.0, far.distance_m, far.speed_mps) == pytest.approx(np.interp(10_000.0, first.distance_m, first.speed_mps), rel=1e-3)


def test_whole_laps_are_the_most_the_deadline_allows():
    sc, lap = scenario(battery_wh=600.0, sun_w=500.0, race={"whole_laps": True}), circuit()
    plan = planner.api.solve(sc, lap, planner.SolveOptions())
    summary = plan.summary()
    laps = summary["laps"]
    assert isinstance(laps, int) and summary["distance_m"] == pytest.approx(laps * 5000.0)
    assert plan.time_s[-1] <= 3600.0 + 1e-6, "the whole laps are driven by the deadline"
    assert (laps + 1) * 5000.0 > summary["relaxed_distance_m"], "one more lap is beyond the farthest plan"
    # and the neighbour really is out of reach: the soonest race over laps + 1 laps arrives late
    more = planner.api.solve(
        planner.scenario_from_dict(with_required_keys({
            "route": {"builtin": "flat_track", "step_m": 500.0}, "car": dict(CAR),
            "battery": {"capacity_wh": 600.0, "initial_soc": 1.0, "min_soc": 0.0, "final_soc": 0.0},
            "solar": {"model": "constant", "power_w": 500.0}, "environment": {"air_density_kg_m3": 1.2},
            "race": {"start": START, "initial_speed_kph": "free", "final_speed_kph": "initial"},
        })),
        lap.repeated(laps + 1), planner.SolveOptions(),
    )
    assert more.time_s[-1] > 3600.0

"""Races for distance by a deadline, and circuits (race.objective = "distance", route.loop).

Each reference is computed here, independently of the planner: a closed-form energy
balance (brentq), a forward-backward maximum-speed profile integrated in time, and the
planner's own minimum-time race read the other way round.  They would catch a free end
that does not move (distance stuck at the guess), a clock at the deadline not enforced,
an objective of the wrong sign, or laps laid end to end at the wrong place.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.optimize import brentq

import planner
from helpers import assert_consistent, node_speed_caps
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


def max_speed_distance(route, car, v_limit, seconds, step_m=0.5):
    """Distance [m] the fastest profile under the limits, full power and full braking
    covers in ``seconds`` from rest: forward-backward in w = v^2 on a 0.5 m grid, each
    step by Heun's rule (the explicit Euler step once used here read the power-limited
    acceleration 0.1 % fast at 2 m), integrated in time."""
    s = np.linspace(0.0, route.length_m, int(route.length_m / step_m) + 1)
    cap = np.minimum(route.speed_limit_at(s) / 3.6, v_limit) ** 2
    ds, mass = np.diff(s), car["mass_kg"]

    def rate(w, braking):
        v = math.sqrt(max(w, 0.0))
        drag, rolling, _ = physics.road_load(v, 0.0, mass=mass, drag_area=car["drag_area_m2"], lift_area=0.0,
                                             mu1=car["mu1"], mu2=0.0, density=1.2)
        if braking:
            return 2.0 * (3000.0 + drag + rolling) / mass
        return 2.0 * (min(1000.0, car["max_drive_power_w"] / max(v, 1e-9)) - drag - rolling) / mass

    w = cap.copy()
    w[0] = 0.0
    for k in range(s.size - 1):
        guess = min(w[k] + ds[k] * rate(w[k], False), cap[k + 1])
        w[k + 1] = min(w[k + 1], max(w[k] + 0.5 * ds[k] * (rate(w[k], False) + rate(guess, False)), 0.0))
    for k in range(s.size - 2, -1, -1):
        guess = w[k + 1] + ds[k] * rate(w[k + 1], True)
        w[k] = min(w[k], w[k + 1] + 0.5 * ds[k] * (rate(w[k + 1], True) + rate(guess, True)))
    v = np.sqrt(w)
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


@pytest.mark.slow
def test_unlimited_energy_on_a_circuit_with_speed_limits_is_the_fastest_profile():
    # A slow zone on the lap (40 km/h over 1 km of 5): the farthest plan by the deadline
    # is still the fastest profile, braking into each zone and accelerating out at full
    # power; found by races to fixed finishes (planner.farthest), since a movable finish
    # cannot keep limit changes on their nodes.  Catches: a finish search that stops
    # short, a limit not kept at its change, a deadline not enforced.
    limits = lambda s: np.where((s >= 1500.0) & (s < 2500.0), 40.0, 90.0)
    lap = circuit(limits=limits)
    sc = scenario(battery_wh=1e5, sun_w=0.0, end="2024-07-20T09:12:00-05:00",
                  race={"initial_speed_kph": 0.0, "final_speed_kph": "free", "max_speed_kph": 90.0}, step_m=250.0)
    plan = planner.api.solve(sc, lap, planner.SolveOptions())
    laid_out = lap.repeated(planner.api.circuit_laps(sc, lap))
    reference = max_speed_distance(laid_out, CAR, 90.0 / 3.6, 720.0)
    summary = plan.summary()
    print(f"\nfastest profile {reference / 1000:.4f} km, plan {plan.distance_m[-1] / 1000:.4f} km "
          f"({summary['distance_search_rule']})")
    assert summary["objective"] == "distance" and len(summary["distance_search"]) >= 2
    assert plan.time_s[-1] <= 720.0 + 1e-6, "the plan ends by the deadline"
    assert np.all(plan.speed_mps <= node_speed_caps(laid_out, plan.distance_m, 90.0) + 1e-6), "the limits hold"
    assert plan.distance_m[-1] == pytest.approx(reference, rel=1e-3)
    resim = summary["resimulation"]
    assert resim["resimulation_time_error"] <= 1e-3 and resim["resimulation_energy_error"] <= 1e-3


def test_energy_limited_race_for_distance_with_a_slow_zone_matches_its_race_to_the_finish():
    # The farthest finish D by T_end, read back: the soonest race to D (a plan the tests
    # make themselves, as a race to a finish) arrives at T_end, and one 0.5 % farther
    # cannot be reached by then.  Catches: a search that returns a nearer finish than the
    # deadline allows (the race to D would arrive early), or a farther one than it allows.
    limits = lambda s: np.where((s >= 6000.0) & (s < 9000.0), 50.0, 100.0)
    route = planner.Route.from_arrays(np.linspace(0.0, 40_000.0, 81), np.full(81, 100.0),
                                      speed_limit_kph=limits(np.linspace(0.0, 40_000.0, 81)), name="slow zone")
    data = {
        "route": {"builtin": "flat_track", "step_m": 500.0}, "car": dict(CAR),
        "battery": {"capacity_wh": 250.0, "initial_soc": 1.0, "final_soc": 0.0},
        "solar": {"model": "constant", "power_w": 400.0}, "environment": {"air_density_kg_m3": 1.2},
        "race": {"start": START, "end": "2024-07-20T09:25:00-05:00", "objective": "distance",
                 "initial_speed_kph": 0.0, "final_speed_kph": "free"},
    }
    plan = planner.api.solve(planner.scenario_from_dict(with_required_keys(data)), route, planner.SolveOptions())
    reached = float(plan.distance_m[-1])
    timed = dict(data, race={k: v for k, v in data["race"].items() if k not in ("end", "objective")})
    soonest = lambda d: planner.api.solve(planner.scenario_from_dict(with_required_keys(timed)),
                                          planner.Route.from_arrays([0.0, d], [100.0, 100.0], speed_limit_kph=[100.0, 100.0])
                                          if d <= 6000.0 else route.truncated(d), planner.SolveOptions())
    at = soonest(reached)
    print(f"\nfarthest by 25 min: {reached / 1000:.4f} km; the race to it arrives at {at.total_time_s:.2f} s")
    assert 6000.0 < reached < 40_000.0, "the deadline falls after the slow zone, before the end"
    assert at.total_time_s == pytest.approx(1500.0, abs=1.0)
    assert soonest(1.005 * reached).total_time_s > 1500.0
    for checked in (plan, at):
        resim = checked.summary()["resimulation"]
        assert resim["resimulation_time_error"] <= 1e-3 and resim["resimulation_energy_error"] <= 1e-3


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


# --------------------------------------------------------------------------------------
# Stages with optional loops (race.loops)
# --------------------------------------------------------------------------------------
BASE_M, LOOP_M, LOOP_AT_KM = 60_000.0, 10_000.0, 30.0


def loop_stage(tmp_path, end, loops=None, battery_wh=1500.0):
    base = tmp_path / "base.csv"
    base.write_text("distance_m,elevation_m\n" + "".join(f"{s:.0f},100\n" for s in np.linspace(0.0, BASE_M, 13)))
    loop = tmp_path / "loop.csv"
    loop.write_text("distance_m,elevation_m\n" + "".join(f"{s:.0f},100\n" for s in np.linspace(0.0, LOOP_M, 5)))
    data = {
        "route": {"file": str(base), "step_m": 1000.0}, "car": dict(CAR),
        "battery": {"capacity_wh": battery_wh, "initial_soc": 1.0, "final_soc": 0.0},
        "solar": {"model": "constant", "power_w": 500.0}, "environment": {"air_density_kg_m3": 1.2},
        "race": {"start": START, "end": end, "objective": "distance", "initial_speed_kph": "free",
                 "final_speed_kph": "initial",
                 "loops": loops if loops is not None else [{"at_km": LOOP_AT_KM, "file": str(loop), "max": 3, "name": "Loop A"}]},
    }
    return planner.scenario_from_dict(with_required_keys(data))


def constant_speed_time_s(distance_m, energy_j):
    """Soonest time over a flat road from a lossless battery, a lap's constant speed: the
    root of (F(v) v / eta + aux - sun) D / v = E [s]."""
    def balance(v):
        drag, rolling, _ = physics.road_load(v, 0.0, mass=300.0, drag_area=0.12, lift_area=0.0, mu1=0.005, mu2=0.0, density=1.2)
        return ((drag + rolling) * v / 0.95 + 30.0 - 500.0) * distance_m / v - energy_j

    return distance_m / brentq(balance, 1.0, 60.0)


def test_a_stage_drives_the_most_loops_that_finish_by_the_close(tmp_path):
    # The closed forms of each loop count: the base alone, 1, 2 and 3 loops of 10 km,
    # driven at the energy balance's constant speed.  A close between the times of 2 and 3
    # loops must give 2.  Catches: loops not laid into the route (the distance would be the
    # base's), a count that is not the largest in time, a count past the close.
    energy = 1500.0 * 3600.0
    times = [constant_speed_time_s(BASE_M + n * LOOP_M, energy) for n in range(4)]
    close_s = 0.5 * (times[2] + times[3])
    end = (planner.scenario_from_dict(with_required_keys({"route": {"builtin": "flat_track"}, "race": {"start": START}})).race.start
           + __import__("datetime").timedelta(seconds=close_s)).isoformat()
    plan = planner.api.solve(loop_stage(tmp_path, end), None, planner.SolveOptions())
    summary = plan.summary()
    print(f"\nclosed forms {[round(t, 1) for t in times]} s, close {close_s:.1f} s; loops {summary['loops_driven']}, "
          f"{summary['distance_m'] / 1000:.3f} km in {summary['total_time_s']:.1f} s ({summary['loops_rule']})")
    assert summary["loops_driven"] == {"Loop A": 2}
    assert summary["distance_m"] == pytest.approx(BASE_M + 2 * LOOP_M, abs=1e-6)
    assert summary["total_time_s"] == pytest.approx(times[2], rel=5e-4)
    assert [entry["loops"]["Loop A"] for entry in summary["loops_search"]] == [3, 2], "3 loops tried first, then 2"
    resim = summary["resimulation"]
    assert resim["resimulation_time_error"] <= 1e-3 and resim["resimulation_energy_error"] <= 1e-3
    assert_consistent(plan, loop_stage(tmp_path, end), planner.Route.from_arrays([0.0, BASE_M + 2 * LOOP_M], [100.0, 100.0]))


@pytest.mark.parametrize("loops, expected", [
    ([{"at_km": 75.0, "file": "loop.csv"}], r"race\.loops\[0\]\.at_km = 75 is not on the base route"),
    ([{"at_km": 30.0}], r"race\.loops\[0\] = .* has no file"),
    ([{"at_km": 30.0, "file": "loop.csv", "laps": 2}], r"unknown key race\.loops\[0\]\.laps"),
    ([{"at_km": 30.0, "file": "loop.csv", "max": 0}], r"race\.loops\[0\]\.max = 0 is outside"),
    ([{"at_km": 30.0, "file": "loop.csv"}, {"at_km": 40.0, "file": "loop.csv"}], r"named 'loop' like an earlier loop"),
], ids=["beyond the base", "no file", "unknown key", "max 0", "same name"])
def test_bad_loops_are_one_sentence(tmp_path, loops, expected):
    # catches: a loop that cannot be laid accepted, a traceback, a sentence without the key
    (tmp_path / "loop.csv").write_text("distance_m,elevation_m\n0,100\n1000,100\n")
    for loop in loops:
        if "file" in loop:
            loop["file"] = str(tmp_path / loop["file"])
    with pytest.raises(planner.InputError) as caught:
        planner.api.solve(loop_stage(tmp_path, ONE_HOUR, loops=loops), None, planner.SolveOptions())
    assert re.search(expected, str(caught.value)) and "\n" not in str(caught.value), str(caught.value)


def test_loops_need_a_race_for_distance(tmp_path):
    # catches: loops accepted in a race to the finish, where no plan ever drives one
    (tmp_path / "x.csv").write_text("distance_m,elevation_m\n0,100\n1000,100\n")
    data = {"route": {"builtin": "flat_track"},
            "race": {"start": START, "loops": [{"at_km": 1.0, "file": str(tmp_path / "x.csv")}]}}
    with pytest.raises(planner.InputError, match=r"race\.loops applies to a race for distance"):
        planner.scenario_from_dict(with_required_keys(data))


def test_a_stage_whose_base_route_cannot_be_finished_drives_as_far_as_it_can_without_loops(tmp_path):
    # A close before even the base route's closed-form time: no loop, and the farthest
    # plan along the base route, whose energy balance is the same closed form read for
    # distance.  Catches: a loop driven on a stage that is not finished, an error instead
    # of the farthest plan.
    energy = 1500.0 * 3600.0
    close_s = 0.97 * constant_speed_time_s(BASE_M, energy)
    end = (planner.scenario_from_dict(with_required_keys({"route": {"builtin": "flat_track"}, "race": {"start": START}})).race.start
           + __import__("datetime").timedelta(seconds=close_s)).isoformat()
    plan = planner.api.solve(loop_stage(tmp_path, end), None, planner.SolveOptions())
    summary = plan.summary()
    def balance(v):  # a constant speed v for the time allowed spends the battery
        drag, rolling, _ = physics.road_load(v, 0.0, mass=300.0, drag_area=0.12, lift_area=0.0, mu1=0.005, mu2=0.0, density=1.2)
        return ((drag + rolling) * v / 0.95 + 30.0 - 500.0) * close_s - energy

    speed = brentq(balance, 1.0, 60.0)
    assert speed < 130.0 / 3.6, "the closed form holds below the race's 130 km/h cap"
    reached = speed * close_s
    print(f"\nfarthest {summary['distance_m'] / 1000:.4f} km by {close_s:.1f} s, closed form {reached / 1000:.4f} km")
    assert summary["loops_driven"] == {"Loop A": 0}
    assert summary["distance_m"] == pytest.approx(reached, rel=5e-4)
    resim = summary["resimulation"]
    assert resim["resimulation_time_error"] <= 1e-3 and resim["resimulation_energy_error"] <= 1e-3

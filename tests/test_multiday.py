"""Races in days (the one core, planner.ocp): driving windows, nights, control stops.

The synthetic races run on a flat road under a stand-in sun whose power while driving is
constant and which, parked, charges only between sunrise and sunset (06:30 to 18:30 on
the race's clock), with the stationary energy integrated exactly here, independently of
the planner.  The WSC test plans the real route of ``routes/wsc.toml`` (slow).
"""

from __future__ import annotations

import csv
import datetime as dt
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import reintegrate
from planner import Race
from planner.api import first_cruise
from planner.ocp.phases import RaceClock
from planner.errors import InputError
from planner.plan import J_PER_WH
from planner.route import Route
from planner.scenario import load_scenario, scenario_from_dict
from required_keys import with_required_keys
from planner.solar import SolarModel
from planner.solver import SolveOptions, solve

START = "2023-10-22T08:00:00+09:30"
WINDOW = ["08:00", "17:00"]
#: Seconds from 08:00 to 17:00, and from 17:00 to 08:00 the next day [s].
DAY_S = 9 * 3600.0
NIGHT_S = 15 * 3600.0
#: The stand-in sun while driving [W], and its parked daylight on the local clock [h].
SUN_W = 500.0
SUNRISE_H, SUNSET_H = 6.5, 18.5
LENGTH_M = 700_000.0


class DaylightSun(SolarModel):
    """Constant power while driving; parked, the same power from sunrise to sunset only."""

    time_dependent = True

    def __init__(self, power_w: float, start: dt.datetime):
        self.power = power_w
        self.midnight_s = (start - start.replace(hour=0, minute=0, second=0)).total_seconds()

    def power_w(self, distance_m, time_s):
        return self.power + 0.0 * distance_m + 0.0 * time_s

    def _daylight(self, day: int) -> tuple[float, float]:
        return (day * 86400.0 + SUNRISE_H * 3600.0 - self.midnight_s, day * 86400.0 + SUNSET_H * 3600.0 - self.midnight_s)

    def stationary_power_w(self, distance_m, time_s):
        t = np.asarray(time_s, dtype=float)
        local = np.mod(t + self.midnight_s, 86400.0) / 3600.0
        return np.where((local >= SUNRISE_H) & (local < SUNSET_H), self.power, 0.0) + 0.0 * np.asarray(distance_m)

    def stationary_energy_j(self, distance_m, t0_s, t1_s):
        """Exact: power times the overlap of [t0, t1] with the daylight of every day."""
        first, last = int(math.floor((t0_s + self.midnight_s) / 86400.0)) - 1, int(math.ceil((t1_s + self.midnight_s) / 86400.0)) + 1
        total = sum(max(0.0, min(t1_s, b) - max(t0_s, a)) for a, b in map(self._daylight, range(first, last + 1)))
        return self.power * total


def flat_route(length_m: float = LENGTH_M) -> Route:
    return Route.from_arrays([0.0, length_m], [100.0, 100.0], name="flat")


def race_scenario(stops=(), capacity_wh: float = 2000.0, step_m: float = 2000.0):
    """A two-day race on the flat road; the scenario's constant sun equals the stand-in's
    driving power, so the tests' re-integration sees the same sun."""
    race = {"start": START, "driving_window": WINDOW}
    if stops:
        race["control_stops"] = list(stops)
    return scenario_from_dict(
        with_required_keys(
            {
                "route": {"builtin": "flat_track", "step_m": step_m},
                "battery": {"capacity_wh": capacity_wh, "initial_soc": 1.0},
                "solar": {"model": "constant", "power_w": SUN_W},
                "race": race,
            }
        )
    )


def the_sun():
    return DaylightSun(SUN_W, dt.datetime.fromisoformat(START))


def phases_of(plan) -> list[slice]:
    """The plan's phases: an event appears twice (arrival, departure) at one distance."""
    cuts = np.flatnonzero(np.diff(plan.distance_m) == 0.0) + 1
    edges = np.r_[0, cuts, plan.distance_m.size]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]


def reintegrated_deviation(plan, scenario, route) -> tuple[float, float]:
    """The tests' own re-integration of every phase from its start state: the summed
    absolute time and energy deviations over the driving time and the throughput [-]."""
    time_gap = energy_gap = throughput = driving = 0.0
    for part in phases_of(plan):
        s, v, e, t = plan.distance_m[part], plan.speed_mps[part], plan.energy_j[part], plan.time_s[part]
        braking = plan.regen_force_n[part] + plan.brake_force_n[part]
        share = np.where(braking > 1e-9, plan.regen_force_n[part] / np.maximum(braking, 1e-12), 1.0)[:-1]
        run = reintegrate(s, v, scenario, route, regen_share=share, initial_energy_j=float(e[0]))
        time_gap += abs(run.total_time_s - float(t[-1] - t[0]))
        energy_gap += abs(run.final_energy_j - float(e[-1]))
        throughput += run.throughput_j
        driving += float(t[-1] - t[0])
    return time_gap / driving, energy_gap / throughput


# --------------------------------------------------------------------------------------
# The clock
# --------------------------------------------------------------------------------------
def test_window_is_on_the_clock_of_the_start_offset():
    race = scenario_from_dict(with_required_keys({"route": {"builtin": "flat_track"}, "race": {"start": "2023-10-22T08:30:00+09:30", "driving_window": WINDOW}})).race
    clock = RaceClock.from_race(race)
    assert clock.first_day == 0
    assert clock.departure_s(0) == 0.0  # the start is inside the window
    assert clock.close_s(0) == 8.5 * 3600.0
    assert clock.open_s(1) == 23.5 * 3600.0
    assert clock.close_s(3) == 3 * 86400.0 + 8.5 * 3600.0
    assert clock.iso(clock.open_s(2)) == "2023-10-24T08:00:00+09:30"
    late = scenario_from_dict(with_required_keys({"route": {"builtin": "flat_track"}, "race": {"start": "2023-10-22T18:00:00+09:30", "driving_window": WINDOW}})).race
    late_clock = RaceClock.from_race(late)
    assert late_clock.first_day == 1 and late_clock.departure_s(1) == 14 * 3600.0


def test_a_control_stop_beyond_the_route_is_refused():
    scenario = race_scenario(stops=[{"distance_km": 800, "minutes": 30, "name": "Far"}])
    with pytest.raises(InputError, match="control_stops"):
        solve(scenario, flat_route(), SolveOptions(), solar_model=the_sun())


# --------------------------------------------------------------------------------------
# (1) Two days, constant daytime sun, known overnight charge
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def two_days():
    scenario, route, sun = race_scenario(), flat_route(), the_sun()
    return scenario, route, sun, solve(scenario, route, SolveOptions(), solar_model=sun)


def test_two_day_race_stops_where_the_clock_says(two_days):
    _, _, _, plan = two_days
    summary = plan.summary()
    days = summary["days"]
    assert [d["day"] for d in days] == [1, 2]
    first, second = days
    assert first["end_time_s"] == pytest.approx(DAY_S, abs=1e-3)
    assert first["end_clock"] == "2023-10-22T17:00:00+09:30"
    assert second["start_time_s"] == pytest.approx(86400.0, abs=1e-9)
    assert second["start_clock"] == "2023-10-23T08:00:00+09:30"
    assert first["stopped_at"] == "roadside" and second["stopped_at"] == "finish"
    # the night is where the plan is at 17:00, at rest, and day 2 leaves from there
    day1 = plan.day_index == 1
    assert plan.distance_m[day1][-1] == pytest.approx(first["end_distance_m"], abs=1e-6)
    assert plan.speed_mps[day1][-1] == 0.0
    assert plan.distance_m[plan.day_index == 2][0] == pytest.approx(first["end_distance_m"], abs=1e-6)
    assert plan.clock_local_h[day1][-1] == pytest.approx(17.0, abs=1e-6)
    assert 0.0 < first["end_distance_m"] < LENGTH_M
    # elapsed time: driving plus the night, nothing more
    assert summary["total_time_s"] == pytest.approx(summary["driving_time_s"] + NIGHT_S, abs=1e-6)
    assert second["end_time_s"] < 86400.0 + DAY_S


def test_two_day_race_gains_exactly_the_overnight_charge(two_days):
    scenario, _, sun, plan = two_days
    first = plan.summary()["days"][0]
    night = sun.stationary_energy_j(first["end_distance_m"], DAY_S, DAY_S + NIGHT_S)
    assert night == pytest.approx(SUN_W * 3 * 3600.0)  # 17:00-18:30 and 06:30-08:00
    end_day1 = plan.energy_j[plan.day_index == 1][-1]
    start_day2 = plan.energy_j[plan.day_index == 2][0]
    assert end_day1 + night < scenario.battery.capacity_j, "the battery has room for the whole night's charge"
    assert start_day2 - end_day1 == pytest.approx(night, abs=1e-6 * scenario.battery.capacity_j)
    assert first["overnight_charge_wh"] == pytest.approx(night / J_PER_WH, abs=1e-3)
    assert plan.final_soc == pytest.approx(scenario.battery.final_soc, abs=1e-6)


def test_two_day_race_drives_one_speed_each_day(two_days):
    """Constant-speed theorem: flat road, constant sun, lossless battery (each day between
    its launch and its coast to rest)."""
    scenario, route, _, plan = two_days
    speeds = []
    for day in (1, 2):
        here = plan.day_index == day
        s, v = plan.distance_m[here], plan.speed_mps[here]
        cruise = v[(s > s[0] + 5000.0) & (s < s[-1] - 5000.0)]
        assert cruise.size > 20
        assert np.ptp(cruise) <= 1e-3 * np.mean(cruise), f"day {day}: {cruise.min():.4f} to {cruise.max():.4f} m/s"
        speeds.append(np.mean(cruise))
    # day 1 ends on the battery floor (its charge can't be taken from the night), so day 2,
    # with the night's charge for a short run, drives faster
    assert speeds[1] > speeds[0]
    time_error, energy_error = reintegrated_deviation(plan, scenario, route)
    assert time_error <= 1e-3 and energy_error <= 1e-3


def test_two_day_plan_writes_days_and_clock(two_days, tmp_path):
    _, _, _, plan = two_days
    plan.write(tmp_path, plot=False)
    with open(tmp_path / "profile.csv") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == plan.distance_m.size
    assert {row["day"] for row in rows} == {"1", "2"}
    assert float(rows[0]["clock_local_h"]) == pytest.approx(8.0)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert [d["day"] for d in summary["days"]] == [1, 2]
    assert summary["stops"] == []
    assert summary["ordering_iterations"] >= 1 and summary["ordering_stable"]


# --------------------------------------------------------------------------------------
# (2) A day end near a control stop
# --------------------------------------------------------------------------------------
CHECKS = [{"distance_km": km, "minutes": 5, "name": f"check {km}"} for km in (100, 200, 300, 400)]


@pytest.fixture(scope="module")
def near_stop():
    """Four short checks on day 1, then a 30-minute stop 500 m beyond where the first
    cruise would stop for the night: the cruise leaves it to the next morning, while the
    optimum (which coasts into the checks instead of paying for speed) can reach it."""
    route, sun = flat_route(), the_sun()
    far = CHECKS + [{"distance_km": 690, "minutes": 30, "name": "Here"}]
    cruise = first_cruise(race_scenario(far), route, solar_model=sun)
    here_km = (cruise.night_m[0] + 500.0) / 1000.0
    scenario = race_scenario(CHECKS + [{"distance_km": here_km, "minutes": 30, "name": "Here"}])
    guess = first_cruise(scenario, route, solar_model=sun)
    plan = solve(scenario, route, SolveOptions(), solar_model=sun)
    return scenario, route, sun, guess, plan


def test_ordering_loop_moves_the_stop_and_converges(near_stop):
    _, _, _, guess, plan = near_stop
    summary = plan.summary()
    assert [e.kind for e in guess.ordering][-2:] == ["night", "stop"], "the first cruise leaves the stop to day 2"
    history = summary["orderings"]
    assert summary["ordering_iterations"] == len(history) >= 2
    assert history[0]["ordering"].endswith("night 0, Here")
    assert summary["ordering_stable"] and "next" not in history[-1]
    assert all(h["status"].startswith("optimal") for h in history)
    here = summary["stops"][-1]
    assert here["name"] == "Here" and here["day"] == 1, "the optimum reaches the stop on day 1"
    assert summary["total_time_s"] <= min(h["arrival_time_s"] for h in history) + 1e-6
    assert summary["resimulation"]["resimulation_time_error"] <= 1e-3
    assert summary["resimulation"]["resimulation_energy_error"] <= 1e-3


def test_no_clock_or_energy_counted_twice(near_stop):
    scenario, route, sun, _, plan = near_stop
    summary = plan.summary()
    for stop in summary["stops"]:
        minutes = stop["minutes"] * 60.0
        if stop["overnight"]:
            # the minutes left at 17:00 are served from 08:00 the next morning
            close = DAY_S + (stop["day"] - 1) * 86400.0
            served = (close - stop["arrival_time_s"]) + (stop["departure_time_s"] - (close + NIGHT_S))
            assert close - minutes <= stop["arrival_time_s"] <= close
        else:
            served = stop["departure_time_s"] - stop["arrival_time_s"]
        assert served == pytest.approx(minutes, abs=1e-6)
        # the charge collected is the sun's over the stop, from arrival to departure
        expected = sun.stationary_energy_j(stop["distance_m"], stop["arrival_time_s"], stop["departure_time_s"])
        assert stop["charge_wh"] * J_PER_WH == pytest.approx(expected, abs=1e-6 * scenario.battery.capacity_j)
    # elapsed = driving + stops + the morning part of split stops + nights
    days = summary["days"]
    nights = sum(days[i + 1]["start_time_s"] - days[i]["end_time_s"] for i in range(len(days) - 1))
    day_stops = sum(
        s["departure_time_s"] - s["arrival_time_s"] for s in summary["stops"] if not s["overnight"]
    )
    assert summary["total_time_s"] == pytest.approx(summary["driving_time_s"] + day_stops + nights, abs=1e-6)
    # energy: what each day gained and spent adds up to the battery's change, and each
    # day's books close
    for day in days:
        assert day["start_energy_wh"] + day["solar_driving_wh"] + day["stop_charge_wh"] - day["energy_out_wh"] == pytest.approx(
            day["end_energy_wh"], abs=1e-6
        )
    change = plan.energy_j[-1] - plan.energy_j[0]
    booked = sum(d["energy_in_wh"] - d["energy_out_wh"] for d in days) * J_PER_WH
    assert booked == pytest.approx(change, abs=1e-6 * scenario.battery.capacity_j)
    time_error, energy_error = reintegrated_deviation(plan, scenario, route)
    assert time_error <= 1e-3 and energy_error <= 1e-3


# --------------------------------------------------------------------------------------
# (3) The World Solar Challenge
# --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_world_solar_challenge_in_days():
    from pathlib import Path

    scenario = load_scenario(Path(__file__).resolve().parents[1] / "routes" / "wsc.toml")
    plan = solve(scenario, options=SolveOptions())
    summary = plan.summary()
    days, stops = summary["days"], summary["stops"]
    battery = scenario.battery
    print(
        f"\nWSC: {len(days)} days, {summary['total_time_h']:.2f} h elapsed, "
        f"{summary['driving_time_s'] / 3600:.2f} h driving, "
        f"{summary['distance_m'] / summary['driving_time_s'] * 3.6:.1f} km/h while driving, "
        f"{summary['solve_time_s']:.1f} s, {summary['ordering_iterations']} orderings"
    )
    assert 4 <= len(days) <= 5
    assert summary["distance_m"] == pytest.approx(3_022_000.0)
    assert np.min(plan.soc) >= battery.min_soc - 1e-6
    assert summary["resimulation"]["min_resimulated_soc"] >= battery.min_soc - 1e-3
    assert battery.final_soc - 1e-6 <= plan.final_soc <= battery.final_soc + 0.01, "near the floor at the finish"
    assert summary["resimulation"]["resimulation_time_error"] <= 1e-3
    assert summary["resimulation"]["resimulation_energy_error"] <= 1e-3
    # every control stop, in order, for its 30 minutes, at rest at its distance
    assert [s["name"] for s in stops] == [s.name for s in scenario.race.control_stops]
    clock = RaceClock.from_race(scenario.race)
    for stop in stops:
        at = np.flatnonzero(np.abs(plan.distance_m - stop["distance_m"]) < 1e-6)
        assert at.size == 2 and np.all(plan.speed_mps[at] == 0.0), stop["name"]
        day = clock.first_day + stop["day"] - 1
        if stop["overnight"]:
            served = clock.close_s(day) - stop["arrival_time_s"] + stop["departure_time_s"] - clock.open_s(day + 1)
        else:
            served = stop["departure_time_s"] - stop["arrival_time_s"]
            assert stop["departure_time_s"] <= clock.close_s(day) + 1e-6
        assert served == pytest.approx(1800.0, abs=1e-6), stop["name"]
        assert clock.departure_s(day) - 1e-6 <= stop["arrival_time_s"] <= clock.close_s(day) + 1e-6
    # each day drives inside its window: 08:30 the first morning, 08:00 after, to 17:00
    for day in days[:-1]:
        assert day["end_clock"].endswith("T17:00:00+09:30")
    assert days[0]["start_clock"] == "2023-10-22T08:30:00+09:30"
    assert all(d["start_clock"].endswith("T08:00:00+09:30") for d in days[1:])
    hours = plan.clock_local_h
    assert np.all((hours >= 8.0 - 1e-6) & (hours <= 17.0 + 1e-6))


# --------------------------------------------------------------------------------------
# (4) Defects of the first multi-day solver, each mended in the one core
# --------------------------------------------------------------------------------------
FLAT_TRACK = Path(__file__).resolve().parents[1] / "routes" / "flat_track.toml"


@pytest.mark.parametrize("initial_soc", [1.0, 0.3])
def test_a_stop_takes_all_the_charge_the_array_gives_unless_the_battery_fills(initial_soc):
    # The first solver's link row E+ <= E- + Q had no lower bound: where charge was worth
    # nothing the plan threw some away (-152.8 Wh of 300 Wh at this stop).  A stop must
    # take what the array gives, or less only where the battery is full.
    stop = [{"distance_km": 10, "minutes": 30, "name": "Mid"}]
    scenario = load_scenario(
        FLAT_TRACK, {"race.max_speed_kph": 60, "race.control_stops": stop, "battery.initial_soc": initial_soc}
    )
    plan = solve(scenario, options=SolveOptions())
    (entry,) = plan.summary()["stops"]
    at = np.flatnonzero(np.abs(plan.distance_m - 10_000.0) < 1e-6)
    before, after = plan.energy_j[at]
    assert after - before == pytest.approx(entry["charge_wh"] * J_PER_WH, abs=1e-9)
    assert entry["charge_wh"] >= 0.0
    full = scenario.battery.max_soc * scenario.battery.capacity_j
    if before + entry["charge_available_wh"] * J_PER_WH <= full:
        assert entry["charge_wh"] == pytest.approx(entry["charge_available_wh"], rel=1e-6), "all of it, with room"
    else:
        assert after == pytest.approx(full, rel=1e-9), "a full battery takes what fits"
    time_error, energy_error = reintegrated_deviation(plan, scenario, Route.from_arrays([0.0, 20_000.0], [100.0, 100.0]))
    assert time_error <= 1e-3 and energy_error <= 1e-3


def hilly_route(length_m: float = 110_000.0) -> Route:
    """Rolling hills, 30 m high every 9 km and 8 m every 3 km."""
    s = np.linspace(0.0, length_m, 1101)
    z = 300.0 + 30.0 * np.sin(2 * np.pi * s / 9000.0) + 8.0 * np.sin(2 * np.pi * s / 3000.0 + 1.0)
    return Route.from_arrays(s, z, name="hills")


@pytest.fixture(scope="module")
def hilly_two_days():
    """A hilly race in two days of the kind the first multi-day solver handed over 0.11 %
    off in energy (it had no refinement): short windows, a control stop, max_soc 0.9, a
    least speed."""
    scenario = scenario_from_dict(
        {
            "route": {"builtin": "flat_track", "step_m": 2000.0},
            "car": {"mass_kg": 300.0, "drag_area_m2": 0.11, "mu1": 0.004, "drive_efficiency": 0.92,
                    "regen_efficiency": 0.8, "max_regen_force_n": 300.0, "max_drive_power_w": 5000.0},
            "battery": {"capacity_wh": 3000.0, "initial_soc": 0.9, "max_soc": 0.9, "min_soc": 0.05, "final_soc": 0.05},
            "solar": {"model": "constant", "power_w": 900.0},
            "race": {
                "start": START,
                "driving_window": ["09:00", "10:30"],
                "max_speed_kph": 65.0,
                "min_speed_kph": 30.0,
                "control_stops": [{"distance_km": 40.0, "minutes": 30, "name": "Check"}],
            },
        }
    )
    route = hilly_route()
    sun = DaylightSun(900.0, dt.datetime.fromisoformat(START))
    plan = solve(scenario, route, SolveOptions(), solar_model=sun)
    return scenario, route, plan


def test_hilly_two_day_race_with_a_stop_passes_its_check(hilly_two_days):
    scenario, route, plan = hilly_two_days
    summary = plan.summary()
    assert len(summary["days"]) >= 2 and [s["name"] for s in summary["stops"]] == ["Check"]
    time_error, energy_error = reintegrated_deviation(plan, scenario, route)
    assert time_error <= 1e-3 and energy_error <= 1e-3


def test_max_soc_below_one_holds_in_the_profile_and_its_resimulation(hilly_two_days):
    # The first solver re-simulated without the ceiling and built its plans with the full
    # capacity as the ceiling: a battery with max_soc = 0.9 could show 0.93 after a night.
    scenario, route, plan = hilly_two_days
    ceiling = scenario.battery.max_soc
    assert np.max(plan.soc) <= ceiling + 1e-9
    check = Race(scenario, route).resimulate(plan)
    for run in check.runs:
        assert np.max(run.energy_j) / scenario.battery.capacity_j <= ceiling + 1e-9
    # the night's charge fills the battery: the ceiling is met, not just never passed
    assert np.max(plan.soc) >= ceiling - 1e-6


def test_the_least_speed_holds_on_a_multiday_plan_away_from_starts_and_stops(hilly_two_days):
    scenario, route, plan = hilly_two_days
    least = scenario.race.min_speed_kph / 3.6
    for part in phases_of(plan):
        s, v = plan.distance_m[part], plan.speed_mps[part]
        away = (s - s[0] > 2000.0) & (s[-1] - s > 2000.0)
        assert away.sum() > 10
        assert np.min(v[away]) >= least - 1e-6
        assert np.min(v[1:-1]) < least, "the ramps into and out of the events are left free"


def test_ctrl_c_during_a_multiday_solve_stops_at_once_and_writes_nothing(tmp_path):
    # The first solver reported an interrupt inside IPOPT as a failed solve ("nonipopt
    # exception thrown") and a one-stretch solve went on to its next start for a minute.
    # Sent to the process group, as a terminal's Ctrl-C is: on a machine whose cache holds
    # no compiled functions yet (a clean CI machine) the planner may be compiling, through
    # a shell that CasADi waits for with SIGINT ignored; the signal sent to the planner
    # alone was lost there and the solve ran to its end.
    out = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, "-m", "planner", "solve", str(FLAT_TRACK.parent / "wsc.toml"), "--out", str(out), "--quiet", "--no-plot"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    time.sleep(6.0)  # past the sun's tables and the cruise: compiling, in the guesses or IPOPT
    sent = time.monotonic()
    os.killpg(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    waited = time.monotonic() - sent
    assert process.returncode == 1
    assert "interrupted" in stderr and "Traceback" not in stderr
    assert waited < 5.0, f"took {waited:.1f} s to stop"
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.slow
def test_world_solar_challenge_by_hermite_simpson():
    scenario = load_scenario(FLAT_TRACK.parent / "wsc.toml", {"solver.transcription": "hermite-simpson", "route.step_m": 4000})
    plan = solve(scenario, options=SolveOptions())
    summary = plan.summary()
    assert summary["transcription"] == "hermite-simpson" and "transcription_fallback" not in summary
    assert summary["resimulation"]["resimulation_time_error"] <= 1e-3
    assert summary["resimulation"]["resimulation_energy_error"] <= 1e-3
    assert len(summary["stops"]) == 9


def test_the_first_cruise_meets_the_wind_as_the_car_heads():
    # The first cruise of a race in days took the wind as if the car drove north: on the
    # southbound WSC a wind from the south (a headwind) made it choose a faster cruise
    # than a tailwind would, an ordering of stops no plan could keep, and IPOPT found none.
    latitude = np.linspace(-12.0, -15.0, 61)
    route = Route.from_arrays(None, np.full(61, 100.0), latitude_deg=latitude, longitude_deg=np.full(61, 131.0), name="south")
    speeds = {}
    for wind_from in (0.0, 180.0):
        scenario = scenario_from_dict(with_required_keys({
            "route": {"builtin": "flat_track", "step_m": 2000.0},
            "battery": {"capacity_wh": 2000.0, "initial_soc": 1.0},
            "solar": {"model": "constant", "power_w": SUN_W},
            "environment": {"wind_speed_mps": 8.0, "wind_from_deg": wind_from},
            "race": {"start": START, "driving_window": WINDOW},
        }))
        speeds[wind_from] = first_cruise(scenario, route, solar_model=the_sun()).speed_mps
    assert speeds[180.0] < speeds[0.0], f"headwind cruise {speeds[180.0]:.2f} m/s, tailwind {speeds[0.0]:.2f} m/s"


def test_a_speed_capped_race_in_days_with_sun_to_spare_spills_it_and_passes_its_check():
    # The WSC capped at 60 km/h failed after 173 s, 10.4 % off in energy: the first
    # multi-day solver's battery rows were equalities (a full battery had to burn the
    # surplus by driving against the brakes) and it re-simulated without the ceiling.
    scenario = scenario_from_dict(with_required_keys({
        "route": {"builtin": "flat_track", "step_m": 2000.0},
        "battery": {"capacity_wh": 800.0, "initial_soc": 1.0},
        "solar": {"model": "constant", "power_w": 1500.0},
        "race": {"start": START, "driving_window": WINDOW, "max_speed_kph": 50.0},
    }))
    route = flat_route(500_000.0)
    plan = solve(scenario, route, SolveOptions(), solar_model=the_sun())
    summary = plan.summary()
    assert len(summary["days"]) == 2
    assert np.max(plan.soc) <= 1.0 + 1e-9 and plan.final_soc > 0.9, "the sun keeps the battery full"
    cruise = plan.speed_mps[(plan.distance_m > 20_000.0) & (plan.distance_m < 200_000.0)]
    assert np.min(cruise) >= 50.0 / 3.6 - 1e-4, "at the cap all along: energy is not what limits it"
    time_error, energy_error = reintegrated_deviation(plan, scenario, route)
    assert time_error <= 1e-3 and energy_error <= 1e-3

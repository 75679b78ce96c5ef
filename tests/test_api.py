"""The notebook API: planner.Race and the plan's frame and typed summaries.

Each test would catch a Race that adds something of its own between the scenario and the
core (a change not applied, or applied to the wrong key; a re-simulation on another
route than the race's; a frame whose columns are not the profile's).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import planner
from planner.plan import DaySummary, StopSummary

ROUTES = Path(__file__).resolve().parents[1] / "routes"


@pytest.fixture(scope="module")
def flat():
    race = planner.Race.from_toml(ROUTES / "flat_track.toml")
    return race, race.solve()


def test_race_solves_as_the_scenario_does(flat):
    race, plan = flat
    direct = planner.solve(planner.load_scenario(ROUTES / "flat_track.toml"))
    assert plan.total_time_s == pytest.approx(direct.total_time_s, rel=1e-12)
    check = race.resimulate(plan)
    assert check.time_error <= 1e-3 and check.energy_error <= 1e-3


def test_with_changes_is_the_same_as_set_and_leaves_the_race_alone(flat):
    race, plan = flat
    heavier = race.with_changes({"car.mass_kg": 400.0})
    assert heavier.scenario.car.mass_kg == 400.0 and race.scenario.car.mass_kg != 400.0
    by_set = planner.solve(planner.load_scenario(ROUTES / "flat_track.toml", ["car.mass_kg=400"]))
    heavy_plan = heavier.solve()
    assert heavy_plan.total_time_s == pytest.approx(by_set.total_time_s, rel=1e-12)
    assert heavy_plan.total_time_s > plan.total_time_s, "a heavier car on the same battery is slower"
    with pytest.raises(planner.InputError):
        race.with_changes({"car.mass_kgg": 1.0})


def test_a_race_from_a_dict_takes_changes_too():
    data = {
        "route": {"builtin": "flat_track", "step_m": 500.0},
        "car": {"mass_kg": 300.0, "drag_area_m2": 0.1, "mu1": 0.004, "drive_efficiency": 0.95, "max_drive_power_w": 4000.0},
        "battery": {"capacity_wh": 300.0},
        "solar": {"model": "constant", "power_w": 800.0},
    }
    race = planner.Race.from_dict(data)
    bigger = race.with_changes({"battery.capacity_wh": 600.0})
    assert bigger.scenario.battery.capacity_wh == 600.0 and race.scenario.battery.capacity_wh == 300.0
    assert bigger.solve().total_time_s < race.solve().total_time_s, "more energy, sooner"


def test_the_frame_is_the_profile(flat):
    _, plan = flat
    frame = plan.to_frame()
    columns = plan.profile_columns()
    assert list(frame.columns) == list(columns)
    assert len(frame) == plan.distance_m.size
    assert np.array_equal(frame["speed_mps"].to_numpy(), plan.speed_mps)
    assert frame["battery_energy_wh"].iloc[-1] == pytest.approx(plan.energy_j[-1] / 3600.0)


def test_days_and_stops_are_typed():
    race = planner.Race.from_toml(
        ROUTES / "flat_track.toml", {"race.control_stops": [{"distance_km": 10, "minutes": 30, "name": "Mid"}]}
    )
    plan = race.solve()
    (stop,) = plan.stops
    assert isinstance(stop, StopSummary) and stop.name == "Mid" and stop.distance_m == 10_000.0
    assert stop.departure_time_s - stop.arrival_time_s == pytest.approx(1800.0)
    assert all(isinstance(day, DaySummary) for day in plan.days) and len(plan.days) == 1
    assert plan.summary()["stops"][0]["charge_wh"] == stop.charge_wh

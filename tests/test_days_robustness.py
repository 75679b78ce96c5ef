"""Races in days that the robustness corpus (``benchmarks/robustness.py``) once failed,
each cut down to a short route and a coarse mesh.

Every plan is driven again by the tests' own re-integration (``tests/helpers.py``:
scipy, the route's own elevation, the battery's ceiling) phase by phase from its start
state, and must agree within 0.1 % in time and in energy.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.api import first_cruise
from planner.route import Route
from planner.scenario import scenario_from_dict
from planner.solver import SolveOptions, solve
from required_keys import with_required_keys
from test_multiday import phases_of, reintegrated_deviation

#: Race start and the day's window: one hour of driving a day [local time].
START = "2023-10-22T08:00:00+09:30"
WINDOW = ["08:00", "09:00"]


def tight_window_race():
    """10 km on the flat at up to 100 km/h with two stops of 20 and 33.6 minutes in a
    one-hour window: a cruise that never slows reaches the finish 24 s before the close,
    a car that brakes into each stop and launches again (300 N on 338 kg) cannot."""
    scenario = scenario_from_dict(
        with_required_keys(
            {
                "route": {"builtin": "flat_track", "step_m": 500.0},
                "car": {"max_drive_force_n": 300.0, "max_brake_force_n": 2000.0},
                "race": {
                    "start": START,
                    "driving_window": WINDOW,
                    "max_speed_kph": 100.0,
                    "initial_speed_kph": 0.0,
                    "final_speed_kph": 0.0,
                    "control_stops": [
                        {"distance_km": 3.0, "minutes": 20.0, "name": "A"},
                        {"distance_km": 6.5, "minutes": 33.6, "name": "B"},
                    ],
                },
            }
        )
    )
    route = Route.from_arrays([0.0, 10_000.0], [100.0, 100.0], name="flat 10 km")
    return scenario, route


def test_a_window_the_fastest_cruise_fills_to_the_second_still_plans():
    """Catches an ordering search that gives up when no plan keeps the fastest cruise's
    order of events: here that order serves both stops and finishes on day 0, which the
    launches and stops make impossible ("the constraints cannot all be met"), while a
    night before the finish (or at a stop) is a plan."""
    scenario, route = tight_window_race()
    cruise = first_cruise(scenario, route)
    assert [e.kind for e in cruise.ordering] == ["stop", "stop"], "the fastest cruise finishes on day 0"
    plan = solve(scenario, route, SolveOptions())
    summary = plan.summary()
    assert len(summary["days"]) >= 2, "no plan finishes on day 0"
    assert summary["orderings"][0]["arrival_time_s"] == np.inf
    assert [s["name"] for s in summary["stops"]] == ["A", "B"]
    for stop in summary["stops"]:
        if not stop["overnight"]:
            assert stop["departure_time_s"] - stop["arrival_time_s"] == pytest.approx(60.0 * next(
                c.minutes for c in scenario.race.control_stops if c.name == stop["name"]), abs=1e-6)
    assert np.max(plan.speed_mps) <= 100.0 / 3.6 + 1e-6
    assert np.max(plan.drive_force_n) <= 300.0 * (1 + 1e-6)
    for part in phases_of(plan):
        assert plan.speed_mps[part][0] == pytest.approx(0.0, abs=1e-6)
        assert plan.speed_mps[part][-1] == pytest.approx(0.0, abs=1e-6)
    time_error, energy_error = reintegrated_deviation(plan, scenario, route)
    assert time_error <= 1e-3 and energy_error <= 1e-3
